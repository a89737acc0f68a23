"""Pinned numbers: a change that alters any learner's results, in any mode, fails here
even though every mode would still agree with every other.

The digests are those of results.csv for a small run of each algorithm. Update them
only for a change meant to alter the results, and say why in its commit.
"""

import hashlib

import pytest

from moomdp import run
from moomdp.core.config import RunConfig
from moomdp.core.results import write_results

PINNED = {
    "dooq": ("99b57988e744554b", "dooq,0,20,170,532.7629936490926,78.2543154895523,3308.6666666666665"),
    "dql": ("8de8cdb88d038813", "dql,0,20,82,520.2814968245463,96.99092417450454,3396.6666666666665"),
    "maql": ("8f248674f4ca11b7", "maql,0,20,92,541.525987298185,1.1045275947071216,2798.0"),
    "saql": ("d0755d8395475b3f", "saql,0,20,387,600.0,53.158772246747894,11203.0"),
}


@pytest.mark.parametrize("mode", ["loopback", "fused"])
@pytest.mark.parametrize("algorithm", sorted(PINNED))
def test_results_are_the_pinned_ones(algorithm, mode, tmp_path):
    rows = run(RunConfig(algorithm=algorithm, trials=2, episodes=40, eval_every=20, seed=11), mode)
    write_results(tmp_path / "results.csv", rows)
    text = (tmp_path / "results.csv").read_text()
    digest, first_row = PINNED[algorithm]
    assert text.splitlines()[1] == first_row
    assert hashlib.sha256(text.encode()).hexdigest()[:16] == digest
