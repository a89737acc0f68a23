"""The agent's kernels compiled ahead of time (``moomdp.learners._kernels``, built by
``pip install -e .``): agent processes run them without loading LLVM, and they give
the numbers the just-in-time kernels give."""

import importlib
import os
import shutil
import subprocess
import sys
import sysconfig
import threading
from pathlib import Path

import numpy as np
import pytest
from conftest import SMALL, loopback_results

from moomdp.app.cli import config_from_args, parser
from moomdp.app.launch import run_processes
from moomdp.core import compiled
from moomdp.core.config import RunConfig
from moomdp.learners.agent import Entries
from moomdp.runtime.fused import FusedRun


def compiler_found() -> bool:
    """Whether pip install could have built the module: without a C compiler it installs
    without it, and the agents compile just in time."""
    return shutil.which((sysconfig.get_config_var("CC") or "cc").split()[0]) is not None


def built_kernels():
    try:
        return importlib.import_module(compiled.AOT_MODULE)
    except ImportError:
        if not compiler_found():
            pytest.skip("no C compiler: the package installed without its kernels compiled ahead of time")
        pytest.fail(f"{compiled.AOT_MODULE} is not built, though a C compiler is here: pip install -e .")


def libraries(pid: int) -> set[str]:
    try:
        return {line.split()[-1] for line in Path(f"/proc/{pid}/maps").read_text().splitlines()}
    except OSError:  # it has exited
        return set()


LARGEST = ["--trials", "1", "--episodes", "2", "--eval-every", "1", "--learn-cap", "20", "--eval-cap", "20"]
LARGEST += ["--grid", "64", "--gold", "1024"]  # two-byte codes for both classes


@pytest.mark.parametrize(
    "flags",
    [
        [*SMALL, "--algorithm", "dooq,dql"],
        [*SMALL, "--algorithm", "saql", "--learn-cap", "100"],  # SAQL's first episodes run thousands of steps
        [*SMALL, "--algorithm", "maql"],
        [*LARGEST, "--algorithm", "dooq"],
        [*LARGEST, "--algorithm", "saql", "--miners", "50"],  # 250 moves: the most one byte holds
    ],
    ids=["dooq,dql", "saql", "maql", "dooq-largest-map", "saql-largest"],
)
def test_agent_processes_load_no_llvm_and_match_loopback(tmp_path, tmp_path_factory, flags):
    """DOO-Q's rule (with DOO-Q's κ and DQL's in one run), Q-learning's on dense rows
    and on MAQL's sparse ones, and the largest sizes a configuration accepts."""
    config = config_from_args(parser().parse_args(["run", *flags]))
    seen: dict[str, set[str]] = {}
    done = threading.Event()

    def watch(procs):
        def poll():
            while not done.is_set():
                for name, proc in procs.items():
                    seen.setdefault(name, set()).update(libraries(proc.pid))
                done.wait(0.05)

        threading.Thread(target=poll, daemon=True).start()

    try:
        run_processes(config, tmp_path, 60.0, watch)
    finally:
        done.set()
    ahead_of_time = compiler_found()  # else every process compiles just in time, as checked
    for agent in config.agent_ids:
        assert any("_kernels" in lib for lib in seen[agent]) == ahead_of_time, agent
        assert any("llvmlite" in lib for lib in seen[agent]) != ahead_of_time, agent
    assert any("llvmlite" in lib for lib in seen["env-server"])  # the env server compiles just in time
    assert (tmp_path / "results.csv").read_text() == loopback_results(tmp_path_factory, flags)


def test_a_kernel_with_arguments_of_other_types_is_refused_not_run():
    kernels = built_kernels()
    name = "learners.qtable.find"
    find = compiled._checked(kernels.learners_qtable_find, name, compiled.EXPORTS[name])
    index, keys, owner = np.full(8, -1, np.int32), np.zeros((4, 2), np.int16), np.full(4, -1, np.int32)
    assert find(index, keys, owner, 0, np.array([3, 4], np.int32)) == -1
    with pytest.raises(TypeError, match="argument 4 is not a C-contiguous 1-D int32 array"):
        find(index, keys, owner, 0, np.array([3, 4], np.int64))
    with pytest.raises(TypeError, match="argument 1 is not a C-contiguous 2-D int16 array"):
        find(index, keys.T, owner, 0, np.array([3, 4], np.int32))
    with pytest.raises(TypeError, match="argument 2 is not a C-contiguous 1-D int32 array"):
        find(index, keys, 0, 0, np.array([3, 4], np.int32))
    with pytest.raises(TypeError, match="argument 3 is not an integer"):
        find(index, keys, owner, 0.0, np.array([3, 4], np.int32))
    with pytest.raises(TypeError, match="takes 5 arguments, not 4"):
        find(index, keys, owner, 0)


def test_a_tuple_argument_is_checked_field_by_field():
    kernels = built_kernels()
    name = "learners.agent.check_entries"
    check = compiled._checked(kernels.learners_agent_check_entries, name, compiled.EXPORTS[name])
    column = np.zeros(1, np.uint32)
    flags, reward = np.zeros(1, np.uint8), np.zeros(1)
    entries = Entries(column, column, column, flags, reward, flags, np.zeros((1, 2), np.uint16))
    track, limits = np.full((1, 5), -1, np.int64), np.full(2, 9, np.int64)
    args = (np.arange(1), 0, 1, np.zeros(1, np.bool_), track, limits)
    assert check(entries, *args) == 0
    with pytest.raises(TypeError, match="argument 0 is not a tuple of 7"):
        check(entries[:6], *args)
    with pytest.raises(TypeError, match="argument 0: argument 6 is not a C-contiguous 2-D uint16 array"):
        check(entries._replace(objects=np.zeros((1, 2), np.uint8)), *args)


def test_a_bound_kernel_checks_its_fixed_arguments_once_and_passes_its_free_ones_first():
    kernels = built_kernels()
    name = "learners.qtable.find"
    find = compiled._checked(kernels.learners_qtable_find, name, compiled.EXPORTS[name])
    index, keys, owner = np.full(8, -1, np.int32), np.zeros((4, 2), np.int16), np.full(4, -1, np.int32)
    keys[2], owner[2] = (3, 4), 1  # row 2 holds key (3, 4) of slot 1
    kernels.learners_qtable_rehash(index, keys, owner, 4)
    with pytest.raises(TypeError, match="from argument 3 on, argument 1 is not a C-contiguous 1-D int32"):
        compiled.bind(find, 1, np.array([3, 4], np.int64))
    with pytest.raises(TypeError, match="takes 5 arguments, not 6"):
        compiled.bind(find, *[owner] * 6)
    assert compiled.bind(find, 1, np.array([3, 4], np.int32))(index, keys, owner) == 2
    assert compiled.bind(find, 0, np.array([3, 4], np.int32))(index, keys, owner) == -1
    assert compiled.bind(find, 1, np.array([4, 3], np.int32))(index, keys, owner) == -1


def run_python(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_a_build_older_than_the_sources_is_not_loaded():
    built_kernels()
    assert (
        run_python(
            "from moomdp.core import compiled; print(repr(compiled.load_ahead_of_time()))"
            "; import moomdp.learners.agent, sys; print('numba' in sys.modules)"
        )
        == "''\nFalse"
    )
    stale = run_python(
        "from moomdp.core import compiled; compiled.source_digest = lambda: 0"
        "; print(compiled.load_ahead_of_time()); import moomdp.learners.agent, sys"
        "; print('numba' in sys.modules)"
    )
    assert stale == f"{compiled.AOT_MODULE} is older than the sources (pip install again to rebuild it)\nTrue"


def test_asking_for_them_after_the_kernels_are_compiled_is_an_error():
    import moomdp.learners.agent  # noqa: F401  (its kernels are decorated: just in time, for this process)

    with pytest.raises(RuntimeError, match="before the kernels' modules are imported"):
        compiled.load_ahead_of_time()


def test_the_builder_compiles_the_sources_beside_an_up_to_date_build():
    """pycc compiles each kernel's Python function, which the build's own functions, what
    an up-to-date build makes the exported kernels, do not have."""
    built_kernels()
    assert (
        run_python(
            "from moomdp.learners import aot; aot.compiler(); from moomdp.learners import qtable"
            "; print(type(qtable.find).__name__)"
        )
        == "CPUDispatcher"
    )


def test_a_kernel_keyed_by_the_sources_is_cached_anew_for_other_sources(tmp_path):
    """numba names a function's disk-cache entry by its own file; the copy of an exported
    kernel that compiled callers call is named by the package's digest as well, so an
    edit of a kernel it calls, in another file, does not leave it cached."""
    (tmp_path / "tiny.py").write_text("def twice(x):\n    return 2 * x\n")
    run = (
        "import sys; sys.path.insert(0, {where!r}); from numba import njit; from moomdp.core import compiled"
        "; compiled.source_digest = lambda: {digest}; import tiny"
        "; print(njit(cache=True)(compiled.keyed_by_sources(tiny.twice))(21))"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    for digest in (0xABC, 0xABC, 0xDEF):
        code = run.format(where=str(tmp_path), digest=digest)
        command = [sys.executable, "-c", code]
        done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=120)
        assert (done.returncode, done.stdout) == (0, "42\n"), done.stderr
    assert sorted(p.name for p in (tmp_path / "cache").rglob("*.nbi")) == [
        "tiny.twice_abc-1.py311.nbi",
        "tiny.twice_def-1.py311.nbi",
    ]


def test_a_fused_run_caches_the_learners_kernel_under_the_sources_digest():
    """The fused loop's ``learn_entries`` goes to the disk cache once, named by the digest,
    for every later loop of another learner or domain to load rather than compile."""
    built_kernels()
    FusedRun(RunConfig(trials=1, episodes=1, eval_every=1)).run()
    root = os.environ.get("NUMBA_CACHE_DIR") or Path(compiled.__file__).parents[1] / "learners"
    entry = f"agent.learn_entries_{compiled.source_digest():x}-*.nbi"
    assert list(Path(root).rglob(entry)), f"no {entry} under {root}"
