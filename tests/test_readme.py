"""The README's commands and code, run as a user would copy them."""

import re
import shlex
from pathlib import Path

from conftest import moomdp

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def section(heading: str) -> str:
    start = README.index(f"## {heading}\n")
    end = README.find("\n## ", start + 1)
    return README[start : end if end > 0 else None]


def python_blocks(heading: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", section(heading), re.S)


def test_the_readme_is_a_guide_with_the_expected_headings():
    assert len(README.splitlines()) <= 260  # a guide; the depth goes in docs/
    headings = re.findall(r"^## (.*)$", README, re.M)
    for wanted in ("Quick start", "Running the components yourself", "Define your own domain",
                   "Python API", "The experiment against the paper", "Read more"):  # fmt: skip
        assert wanted in headings
    for link in re.findall(r"\]\((docs/[^)#]+)\)", README):
        assert (Path(__file__).resolve().parents[1] / link).exists(), link


def test_the_quick_start_commands_work_as_written(tmp_path):
    block = section("Quick start").split("\n\n")[1]
    commands = [shlex.split(line) for line in block.splitlines() if line.strip()]
    assert [c[:2] for c in commands] == [["moomdp", "run"], ["moomdp", "plot"], ["moomdp", "domains"],
                                         ["moomdp", "run"]]  # fmt: skip
    for command in commands:
        done = moomdp(*command[1:], cwd=tmp_path, timeout=300)
        assert done.returncode == 0, (command, done.stderr)
    assert (tmp_path / "quick" / "curves.png").stat().st_size > 10_000
    climb = (tmp_path / "climb" / "results.csv").read_text().splitlines()
    dooq = [row.split(",")[4] for row in climb if row.startswith("dooq,") and ",5000," in row]
    iql = [float(row.split(",")[4]) for row in climb if row.startswith("iql,") and ",5000," in row]
    assert dooq == ["41.0"] * 5 and len(iql) == 5 and max(iql) < 41  # the optimum: DOO-Q's only


def test_the_tutorial_domain_runs_as_written(capsys):
    (code,) = python_blocks("Define your own domain")
    exec(compile(code, "README.md", "exec"), {})
    assert "Row(algorithm='dooq'" in capsys.readouterr().out


def test_the_learner_example_runs_as_written_from_the_repositorys_root(tmp_path):
    line = next(x for x in section("Your own learner").splitlines() if x.strip().startswith("moomdp run"))
    short = line.replace("--trials 10 --episodes 2000", "--trials 1 --episodes 20 --eval-every 10")
    command = shlex.split(short)
    command[command.index("--out") + 1] = str(tmp_path)
    done = moomdp(*command[1:], cwd=Path(__file__).resolve().parents[1])
    assert done.returncode == 0, done.stderr
    algorithms = {row.split(",")[0] for row in (tmp_path / "results.csv").read_text().splitlines()[1:]}
    assert algorithms == {"dooq", "examples.hysteretic:HystereticQ"}


def test_the_predator_prey_command_runs_as_written(tmp_path):
    line = next(x for x in section("Predator-Prey").splitlines() if x.strip().startswith("moomdp run"))
    short = line.replace(
        "--trials 5 --episodes 300 --eval-every 50", "--trials 2 --episodes 10 --eval-every 5"
    )
    command = shlex.split(short)
    command[command.index("--out") + 1] = str(tmp_path)
    done = moomdp(*command[1:])
    assert done.returncode == 0, done.stderr
    rows = (tmp_path / "results.csv").read_text().splitlines()[1:]
    assert [row.split(",")[:3] for row in rows] == [["dooq", t, e] for t in "01" for e in ("5", "10")]


def test_the_python_api_example_runs(tmp_path):
    (code,) = python_blocks("Python API")
    small = code.replace("trials=5, episodes=300", "trials=2, episodes=20, eval_every=10")
    namespace: dict = {}
    exec(compile(small, "README.md", "exec"), namespace)
    assert namespace["rows"] and namespace["rows"][0].algorithm == "dooq"
