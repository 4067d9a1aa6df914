"""`fabsim device ...` through the real command line, against the emulators."""
import json
import subprocess
import sys


def fabsim(*args, cwd):
    return subprocess.run([sys.executable, "-m", "fabsim", "device", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_dip_emulated(tmp_path):
    log = tmp_path / "logs" / "dip.jsonl"
    r = fabsim("dip", "--emulate", "--speed", 5, "--depth", 20, "--gap", 5, "--activation", 2, "--hold", 1,
               "--time-scale", 100, "--log", log, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "dip: done" in r.stderr
    recs = [json.loads(x) for x in log.read_text().splitlines()]
    assert recs[-1]["event"] == "end" and recs[-1]["status"] == "done"
    plan = next(x for x in recs if x["event"] == "plan")
    assert plan["dip_feed_mm_min"] == 300.0 and plan["commands"][1] == "G21 G90 G53 G1 Z-127.000 F300.0"
    warn = [x["message"] for x in recs if x["event"] == "warning"]
    assert any("600 mm/min is above the stage's max rate $112 = 500" in w for w in warn)   # approach, raise clamped


def test_thermoform_emulated(tmp_path):
    r = fabsim("thermoform", "--emulate", "--heat-time", 20, "--cool-time", 5, "--time-scale", 200,
               "--log", tmp_path / "tf.jsonl", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "tf.jsonl").exists()


def test_bad_input_one_line_nothing_written(tmp_path):
    for args, msg in ((("--emulate", "--depth", 20, "--speed", 12), "outside the dipping motor's 0-10 mm/s"),
                      (("--emulate", "--depth", 20, "--gap", 0.1), "needs 1.25 mm to reach 5 mm/s"),
                      (("--depth", 20), "give --port"),
                      (("--emulate",), "give --depth"),
                      (("--emulate", "--from-report", tmp_path / "none.json"), "report not found"),
                      (("--port", tmp_path / "nodev", "--depth", 20), "cannot open")):
        r = fabsim("dip", *args, "--log", tmp_path / "out" / "dip.jsonl", cwd=tmp_path)
        assert r.returncode == 2, (args, r.stderr)
        assert r.stderr.count("\n") == 1 and msg in r.stderr, (args, r.stderr)
        assert not (tmp_path / "out").exists()


def _start_dip(tmp_path, log):
    import os
    return subprocess.Popen([sys.executable, "-m", "fabsim", "device", "dip", "--emulate", "--depth", "20",
                             "--activation", "600", "--time-scale", "20", "--log", str(log)], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))


def _wait_for(path, text, timeout=30):
    import time
    end = time.time() + timeout
    while time.time() < end:
        if path.exists() and text in path.read_text():
            return
        time.sleep(0.05)
    raise AssertionError(f"{text} never appeared in {path}")


def test_ctrl_c_stops_the_job_and_keeps_the_log(tmp_path):
    import signal
    log = tmp_path / "dip.jsonl"
    p = _start_dip(tmp_path, log)
    _wait_for(tmp_path / "dip.jsonl.partial", '"wait activation"')
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    recs = [json.loads(x) for x in log.read_text().splitlines()]
    assert recs[-1]["status"] == "stopped" and "stop pressed during wait activation" in recs[-1]["message"]
    assert any(x["event"] == "safe_stop" for x in recs)


def test_killed_process_leaves_a_readable_partial_log(tmp_path):
    log = tmp_path / "dip.jsonl"
    p = _start_dip(tmp_path, log)
    part = tmp_path / "dip.jsonl.partial"
    _wait_for(part, '"wait activation"')
    p.kill()
    p.communicate(timeout=30)
    recs = [json.loads(x) for x in part.read_text().splitlines()]     # every line complete
    assert [x["step"] for x in recs if x["event"] == "step"][-1] == "wait activation"
    assert not log.exists()
