import math

from moomdp.domains.goldmine.table2 import table2


def truncated(x: int) -> str:
    """Two significant digits, truncated as the paper prints them (7.48e11 -> 7.4e11)."""
    exp = int(math.log10(x))
    return f"{x // 10 ** (exp - 1) / 10:.1f}e{exp}"


def test_paper_numbers_for_5x5_3_miners_6_gold():
    sizes = table2(w=25, m=3, p=6, q=5)
    entries = {alg: s * a for alg, (s, a) in sizes.items()}
    assert {alg: truncated(n) for alg, n in entries.items()} == {
        "saql": "1.7e11",
        "maql": "7.4e11",
        "dooq": "2.9e10",
        "iql": "2.9e10",
        "dql": "2.4e13",
    }
    assert sizes["dooq"] == (25 * 325 * 736281, 5) and sizes["maql"] == (sizes["dooq"][0], 125)
    assert sizes["saql"] == (25**3 * 736281, 15) and sizes["dql"] == (25**3 * 26**6, 5)
