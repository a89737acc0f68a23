"""A user's mistake or a missing peer: one clear line, a non-zero exit, no hang."""

import os

from conftest import moomdp, one_line_error, spawn, wait_until_joined

from moomdp.app.launch import free_port


def test_unknown_domain_or_domain_parameter_value():
    done = moomdp("run", "--loopback", "--preset", "nope")
    assert done.returncode == 1
    assert one_line_error(done, done.stderr) == (
        "moomdp run: error: domain goldmine: preset must be one of paper, bracis2016"
    )
    done = moomdp("run", "--loopback", "--domain", "nope")
    assert one_line_error(done, done.stderr) == (
        "moomdp run: error: unknown domain 'nope' (registered: climbing, goldmine, predator-prey, pursuit)"
    )
    done = moomdp("run", "--loopback", "--domain-arg", "grid")
    assert one_line_error(done, done.stderr) == "moomdp run: error: --domain-arg 'grid' is not KEY=VALUE"


def test_unknown_flag():
    done = moomdp("agent", "--agent", "miner-0", "--frobnicate")
    assert done.returncode == 2
    assert "unrecognized arguments: --frobnicate" in one_line_error(done, done.stderr)


def test_out_of_range_value():
    done = moomdp("run", "--loopback", "--trials", "0")
    assert done.returncode == 1
    assert one_line_error(done, done.stderr) == "moomdp run: error: trials must be between 1 and 10,000"


def test_a_malformed_zenoh_environment_variable():
    """Zenoh panics on a ZENOH_RUNTIME it cannot parse: one line that points at it."""
    env = {**os.environ, "ZENOH_RUNTIME": ""}
    # --timeout 5: should Zenoh ever accept the value, the server ends on its own with
    # another error instead of outliving the test's wait
    listen = f"tcp/127.0.0.1:{free_port()}"
    done = moomdp("env-server", "--listen", listen, "--timeout", "5", timeout=30, env=env)
    assert done.returncode == 1
    line = one_line_error(done, done.stderr)
    assert line.startswith("moomdp env-server: error: cannot open a Zenoh session: Zenoh panicked ("), line
    assert line.endswith("check the ZENOH_* environment variables"), line


def test_negative_spin():
    done = moomdp("agent", "--agent", "miner-0", "--spin-ms", "-1")
    assert done.returncode == 1
    assert one_line_error(done, done.stderr) == "moomdp agent: error: --spin-ms must be at least 0, not -1"


def test_bad_chunk_sizes_and_workers(tmp_path):
    out = ["--out", str(tmp_path)]
    for flags, message in [
        (["--chunk", "dql=0"], "--chunk takes N or ALGORITHM=N with N at least 1, not 'dql=0'"),
        (["--chunk", "ten"], "--chunk takes N or ALGORITHM=N with N at least 1, not 'ten'"),
        (["--algorithms", "dooq", "--chunk", "dql=5"], "--chunk names dql, which is not one of dooq"),
        (["--workers", "0"], "--workers must be at least 1"),
    ]:
        done = moomdp("experiment", *flags, *out)
        assert done.returncode == 1
        assert one_line_error(done, done.stderr) == f"moomdp experiment: error: {message}"
    assert not any(tmp_path.iterdir())  # nothing started


def test_a_run_too_short_to_evaluate_says_so(tmp_path):
    done = moomdp(
        "run", "--loopback", "--trials", "1", "--episodes", "3", "--eval-every", "5", "--out", str(tmp_path)
    )
    assert done.returncode == 0, done.stderr
    assert "no evaluation episode ran: the first comes after --eval-every 5" in done.stdout
    assert (tmp_path / "results.csv").read_text().count("\n") == 1  # the header alone


def test_unreachable_endpoint():
    done = moomdp("agent", "--agent", "miner-0", "--connect", f"tcp/127.0.0.1:{free_port()}", timeout=60)
    assert done.returncode == 1
    assert "cannot open a Zenoh session: Unable to connect" in one_line_error(done, done.stderr)


def test_broken_zenoh_config(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    done = moomdp("env-server", "--zenoh-config", str(bad))
    assert done.returncode == 1
    assert f"invalid Zenoh configuration in {bad}" in one_line_error(done, done.stderr)


def test_no_orchestrator(router):
    done = moomdp("env-server", "--connect", router, "--run-id", "lonely", "--timeout", "1.5")
    assert done.returncode == 1
    assert "no run configuration on moomdp/lonely/config after 1.5 s" in one_line_error(done, done.stderr)


def test_missing_component_is_named(router, tmp_path):
    # long enough for the others to start and join on a loaded machine: only miner-1 is missing
    common = ["--run-id", "r", "--connect", router, "--timeout", "10"]
    orch = spawn("orchestrator", *common, "--trials", "1", "--out", str(tmp_path))
    others = [
        spawn("env-server", *common),
        spawn("agent", "--agent", "miner-0", *common),
        spawn("agent", "--agent", "miner-2", *common),
    ]
    _, err = orch.communicate(timeout=60)
    assert orch.returncode == 1
    assert "waiting for miner-1 (agent) to join run r" in one_line_error(orch, err)
    for proc in others:
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 1 and "aborted the run" in one_line_error(proc, err)


def test_agent_id_not_in_the_run(router, tmp_path):
    common = ["--run-id", "r", "--connect", router, "--timeout", "3"]
    orch = spawn("orchestrator", *common, "--trials", "1", "--out", str(tmp_path))
    done = moomdp("agent", "--agent", "miner-5", *common)
    assert done.returncode == 1
    assert "agent id miner-5 is not in run r (its agents are miner-0, miner-1, miner-2)" in one_line_error(
        done, done.stderr
    )
    orch.communicate(timeout=60)


def test_plot_of_something_else(tmp_path):
    bad = tmp_path / "x.csv"
    bad.write_text("a,b\n1,2\n")
    done = moomdp("plot", str(bad), "-o", str(tmp_path / "x.png"))
    assert done.returncode == 1
    assert "is not a results.csv" in one_line_error(done, done.stderr)
    missing = moomdp("plot", str(tmp_path / "nope.csv"))
    assert missing.returncode == 1 and "No such file" in one_line_error(missing, missing.stderr)


def test_a_second_process_with_a_live_agent_id_is_refused(router):
    common = ["--run-id", "r", "--connect", router, "--timeout", "5"]
    first = spawn("agent", "--agent", "miner-1", *common)
    wait_until_joined(router, "r", 1)
    second = moomdp("agent", "--agent", "miner-1", *common)
    assert second.returncode == 1
    assert (
        one_line_error(second, second.stderr)
        == "moomdp agent: error: another miner-1 is already running in run r"
    )
    first.terminate()
    first.wait(10)


def test_sizes_and_numbers_that_cannot_run_are_refused_before_any_work(tmp_path):
    out = ["--out", str(tmp_path / "out")]
    for flags, message in [
        (["--seed", "99999999999999999999999"], "seed must be between 0 and 9223372036854775807 (2**63 - 1)"),
        (["--trials", "1000000000"], "trials must be between 1 and 10,000"),
        (["--episodes", "10000000000"], "episodes must be between 1 and 1,000,000,000"),
        (
            ["--first-trial", "4294967296"],
            "first-trial plus the run's trials must stay below 4,294,967,296 (32-bit trial numbers)",
        ),
        (["--eval-cap", "4294967296"], "eval-cap must be between 1 and 4,294,967,295"),
        (["--timeout", "0"], "--timeout must be above 0, not 0"),
        (["--timeout", "-1"], "--timeout must be above 0, not -1"),
        (["--spin-ms", "-1"], "--spin-ms must be at least 0, not -1"),
    ]:
        done = moomdp("run", "--loopback", *flags, *out)
        assert done.returncode == 1, flags
        assert one_line_error(done, done.stderr) == f"moomdp run: error: {message}"
    assert not (tmp_path / "out").exists()


def test_an_agent_id_with_wildcards_is_refused():
    done = moomdp("agent", "--agent", "*")
    assert done.returncode == 1
    assert (
        one_line_error(done, done.stderr)
        == "moomdp agent: error: agent id '*' must be 1-64 of A-Z a-z 0-9 _ -"
    )


def test_out_naming_a_file_is_refused_at_once(tmp_path):
    (tmp_path / "taken").write_text("")
    for command in (["run", "--loopback"], ["experiment", "--loopback"], ["orchestrator"]):
        done = moomdp(*command, "--out", str(tmp_path / "taken"))
        assert done.returncode == 1, command
        assert one_line_error(done, done.stderr).endswith(
            f"--out {tmp_path / 'taken'} is a file, not a directory"
        )


def test_a_billion_episodes_start_at_once(tmp_path):
    """The schedule is computed per episode: the run starts, and its time limit stops it."""
    done = moomdp(
        "run", "--loopback", "--trials", "1", "--episodes", "1000000000", "--eval-every", "1",
        "--eval-cap", "1", "--time-limit", "1", "--out", str(tmp_path),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "trial 0 stopped at its time limit" in done.stderr


def test_plot_to_an_unknown_image_format(tmp_path):
    done = moomdp("plot", "results.csv", "-o", str(tmp_path / "p.xyz"))
    assert done.returncode == 1
    line = one_line_error(done, done.stderr)
    assert line.startswith(
        f"moomdp plot: error: cannot write {tmp_path / 'p.xyz'}: the file name must end in"
    ), line
    assert ".png" in line


def test_a_garbled_zenoh_runtime_variable_prints_one_line_not_a_rust_panic():
    env = {**os.environ, "ZENOH_RUNTIME": "garbage"}
    done = moomdp(
        "env-server", "--listen", f"tcp/127.0.0.1:{free_port()}", "--timeout", "5", timeout=30, env=env
    )
    assert done.returncode == 1
    assert "check the ZENOH_* environment variables" in one_line_error(done, done.stderr)
    assert "panicked at" not in done.stderr and "backtrace" not in done.stderr, done.stderr


def test_domain_parameters_from_a_file_that_flags_override(tmp_path):
    from moomdp.app.cli import config_from_args, parser

    given = tmp_path / "pursuit.json"
    given.write_text('{"grid": 6, "preys": 2}')
    flags = ["run", "--domain", "pursuit", "--domain-args", str(given), "--domain-arg", "grid=7"]
    args = parser().parse_args(flags)
    assert config_from_args(args).domain_args == {"grid": 7, "preys": 2, "leap_prob": 0.8}
    given.write_text("[1]")
    done = moomdp("run", "--loopback", "--domain-args", str(given))
    assert one_line_error(done, done.stderr) == (
        f"moomdp run: error: --domain-args {given}: not a JSON object of parameter names and values"
    )
    done = moomdp("run", "--loopback", "--domain-args", str(tmp_path / "none.json"))
    missing = f"moomdp run: error: --domain-args {tmp_path}/none.json:"
    assert one_line_error(done, done.stderr).startswith(missing)


def test_what_the_fused_engine_cannot_run(tmp_path):
    done = moomdp("run", "--fused", "--domain", "climbing", "--out", str(tmp_path))
    assert done.returncode == 1
    assert one_line_error(done, done.stderr) == (
        "moomdp run: error: domain climbing has no compiled transition (Domain.coded), which the fused "
        "engine runs"
    )
    assert not any(tmp_path.iterdir())
    done = moomdp("run", "--fused", "--loopback")
    assert done.returncode == 2
    line = one_line_error(done, done.stderr)
    assert line.endswith("argument --loopback: not allowed with argument --fused")
