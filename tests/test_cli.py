"""The command line: every subcommand, its exit codes, one-line errors."""

import json

import numpy as np
import pytest

import catmdp
from catmdp import io
from catmdp.cli import main
from catmdp.demo import lift_zigzag


def test_demo(capsys):
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "Pushout" in out and "stitched policy optimal:     yes" in out and "demo passed" in out


def test_verify_builtins_and_saved(tmp_path, capsys):
    assert main(["verify"]) == 0
    assert "gap max(v* - v_stitched) = 80" in capsys.readouterr().out  # the counterexample at 9/10
    Z = lift_zigzag()
    io.save(Z, tmp_path / "z.npz")
    assert main(["verify", str(tmp_path / "z.npz"), "--gamma", "1/2"]) == 0
    from catmdp.theorem3 import counterexample
    io.save(counterexample(), tmp_path / "bad.npz")
    assert main(["verify", str(tmp_path / "bad.npz")]) == 1


def test_verify_laws_small(capsys):
    assert main(["verify", "--laws", "--cases", "5"]) == 0
    out = capsys.readouterr().out
    assert "pushout universal property" in out and "Theorem 3" in out


def test_check_pushout_minimize_convert_solve(tmp_path, capsys):
    Z = lift_zigzag()
    reached, into_lift = Z.interfaces[0]
    io.save(reached, tmp_path / "n.npz")
    io.save(into_lift, tmp_path / "m.npz")
    assert main(["check", str(tmp_path / "n.npz"), "--full"]) == 0
    assert main(["pushout", str(tmp_path / "n.npz"), str(tmp_path / "m.npz"), "-o", str(tmp_path / "c.npz")]) == 0
    C = io.load(tmp_path / "c.npz")
    assert C.n_states == 6
    assert main(["minimize", str(tmp_path / "c.npz"), "-o", str(tmp_path / "q.npz")]) == 0
    assert main(["convert", str(tmp_path / "c.npz"), str(tmp_path / "c.json")]) == 0
    assert catmdp.MDP.from_dict(json.loads((tmp_path / "c.json").read_text())).same_as(C)
    assert main(["convert", str(tmp_path / "c.json"), str(tmp_path / "c.tra")]) == 0
    assert main(["solve", str(tmp_path / "c.tra"), "--gamma", "9/10", "--exact"]) == 0
    assert main(["solve", str(tmp_path / "c.npz"), "--gamma", "0.9", "-o", str(tmp_path / "v.npz")]) == 0
    assert np.load(tmp_path / "v.npz")["policy"].shape == (6,)


def test_check_reports_violations_with_exit_1(tmp_path, capsys):
    M = lift_zigzag().components[1]
    bad = catmdp.Morphism(M, M, [1, 0, 2], [0, 1, 2, 3])
    io.save(bad, tmp_path / "bad.npz")
    assert main(["check", str(tmp_path / "bad.npz")]) == 1
    assert "not a morphism" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [["check", "/nonexistent.npz"], ["solve", "/nonexistent.npz"],
                                  ["solve", "x.json", "--gamma", "abc"]])
def test_bad_input_is_one_line_and_exit_2(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.json").write_text(json.dumps({"states": ["s"], "actions": {}}))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]
