"""``fuzzyjax train / evaluate / record``, the protocols and ``report`` end to end, and one-line
errors with exit code 2."""

import contextlib
import csv
import io
import json
import shlex
import shutil
from pathlib import Path

import pytest
import yaml

from fuzzyjax import cli

# after a failed read of a damaged checkpoint, tensorstore callbacks report "Event loop is closed"
# as unraisable exceptions (see tests/test_checkpoint.py); the CLI hides exactly those
pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")

SIMULATE = str(Path(__file__).parents[1] / "configs/pressing_small.yaml")


def write_config(tmp_path: Path, data_path: Path) -> Path:
    config = {
        "data": {"path": str(data_path), "simulate": SIMULATE},
        "split": {"fraction": 0.5},
        "fit": {
            "clustering": {"n_rules": 3, "fcm_m": 1.5},
            "finetune": {"method": "gradient", "epochs": 4, "batch_size": 64, "steps_per_epoch": 2, "patience": 100},
        },
        "checkpoint": {"every": 2},
        "output": str(tmp_path / "run"),
        "record": {"trials": 2},
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


@pytest.fixture(scope="module")
def trained(data_path, tmp_path_factory):
    """A finished run: (config path, run folder, stdout of `train --record`)."""
    pytest.importorskip("rerun")  # a required dependency, missing only where it cannot be installed
    tmp = tmp_path_factory.mktemp("cli")
    config = write_config(tmp, data_path)
    out = io.StringIO()  # a module fixture cannot use capsys
    with contextlib.redirect_stdout(out):
        assert cli.main(["train", str(config), "--record"]) == 0
    return config, tmp / "run", out.getvalue()


def one_line_error(capsys, command: str) -> str:
    """The error line (the last one on stderr; progress lines may precede it), without traceback."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert lines[-1].startswith(f"fuzzyjax {command}: error: ") and "Traceback" not in err, err
    return lines[-1]


def test_train_prints_the_table_and_writes_checkpoint_model_and_recording(trained):
    _, run, out = trained
    assert "SRMSE [N]" in out and "NRMSE" in out
    assert [line.split()[0] for line in out.splitlines()[-4:]] == ["all", "shallow", "medium", "deep"]
    for name in ("config.yaml", "metrics.json", "recording.rrd", "model", "checkpoints/4"):
        assert (run / name).exists(), name


def test_evaluate_and_record_use_the_trained_model(trained, capsys, tmp_path):
    _, run, out = trained
    assert cli.main(["evaluate", str(run)]) == 0
    table = capsys.readouterr().out
    assert table.splitlines()[1:] == out.splitlines()[-6:]  # the same table as at the end of train
    assert cli.main(["record", str(run), "--out", str(tmp_path / "again.rrd")]) == 0
    assert (tmp_path / "again.rrd").stat().st_size > 0


BAD_CONFIGS = {  # --set override -> start of the message after "error: "
    "unknown key": (["fit.clustering.n_rule=3"], "fit.clustering: unknown key(s) ['n_rule']; allowed:"),
    "wrong type": (["checkpoint.every=often"], "checkpoint.every: must be int, got 'often'"),
    "out of range": (["split.fraction=1.5"], "split.fraction: must be in (0, 1), got 1.5"),
    "missing data file": (
        ["data.path=nowhere.npz", "data.simulate=nowhere.yaml"],
        "data.path: nowhere.npz not found, and data.simulate: nowhere.yaml not found",
    ),
    "calibration coverage": (["calibration.coverage=1.5"], "calibration.coverage: must be in (0, 1), got 1.5"),
    "too few calibration trials": (
        ["calibration.trials=0.2"],
        "calibration.trials: 0.2 of 3 training trials gives 1 calibration trials; split-conformal calibration "
        "needs at least 2",
    ),
    "type-1 model calibrated": (
        ["calibration.trials=0.67", "fit.model.membership=gauss"],
        "calibration: needs an IT2 model (fit.model.membership gauss_std or gauss_mean)",
    ),
}


@pytest.mark.parametrize("kind", BAD_CONFIGS)
def test_bad_config_is_one_line_and_exit_code_2(kind, data_path, tmp_path, capsys):
    sets, message = BAD_CONFIGS[kind]
    config = write_config(tmp_path, data_path)
    argv = ["train", str(config)] + [a for s in sets for a in ("--set", s)]
    assert cli.main(argv) == 2
    assert one_line_error(capsys, "train").removeprefix("fuzzyjax train: error: ").startswith(message)
    assert not (tmp_path / "run").exists()  # refused before any work


def test_the_program_turns_mujoco_rendering_off_unless_the_user_set_it(monkeypatch, capsys):
    import os
    import subprocess
    import sys

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    assert os.environ["MUJOCO_GL"] == "disable"
    monkeypatch.setenv("MUJOCO_GL", "egl")
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    assert os.environ["MUJOCO_GL"] == "egl"
    # with rendering off, importing mujoco starts no glfw library probe (a Python child process)
    code = "import mujoco, sys; print('glfw' in sys.modules)"
    env = {**os.environ, "MUJOCO_GL": "disable"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_missing_config_file(tmp_path, capsys):
    assert cli.main(["train", str(tmp_path / "none.yaml")]) == 2
    assert one_line_error(capsys, "train").endswith("none.yaml: config file not found")


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ValueError, match="config file not found"):
        cli.main(["--debug", "train", str(tmp_path / "none.yaml")])


def fresh_run(data_path, tmp_path, capsys) -> tuple[Path, Path]:
    """A run of its own to damage (resuming needs the config it was trained with, output included)."""
    config = write_config(tmp_path, data_path)
    assert cli.main(["train", str(config)]) == 0
    capsys.readouterr()
    return config, tmp_path / "run"


def _truncate_manifest(step_dir: Path) -> None:
    manifest = step_dir / "state" / "manifest.ocdbt"
    manifest.write_bytes(manifest.read_bytes()[: manifest.stat().st_size // 2])


def test_corrupt_checkpoint_is_reported_and_resume_falls_back(data_path, tmp_path, capsys):
    config, run = fresh_run(data_path, tmp_path, capsys)
    # as if killed after its last checkpoint, before the model was written
    shutil.rmtree(run / "model")
    (run / "metrics.json").unlink()
    ckpts = run / "checkpoints"
    _truncate_manifest(ckpts / "4")
    assert cli.main(["train", "--resume", str(run)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert any(line.startswith(f"{ckpts / '4'}: incomplete or corrupt checkpoint") for line in err), err
    assert f"{ckpts}: falling back to step 2, the newest intact one (the corrupt kept as 4.corrupt)" in err
    assert "Traceback" not in "\n".join(err) and (ckpts / "4.corrupt").is_dir() and (ckpts / "4").is_dir()
    for step in ("2", "4"):
        _truncate_manifest(ckpts / step)
    (run / "metrics.json").unlink()
    assert cli.main(["train", "--resume", str(run)]) == 2
    assert one_line_error(capsys, "train").endswith("no intact checkpoint step: every saved step (4, 2) is corrupt")


def test_deleted_checkpoints_and_model_are_reported(data_path, tmp_path, capsys):
    config, run = fresh_run(data_path, tmp_path, capsys)
    shutil.rmtree(run / "checkpoints")
    assert cli.main(["train", "--resume", str(run)]) == 2
    assert one_line_error(capsys, "train").endswith("checkpoints: no complete checkpoint to resume from")
    shutil.rmtree(run / "model")
    assert cli.main(["evaluate", str(run)]) == 2
    assert one_line_error(capsys, "evaluate").endswith("model: model folder not found")
    assert cli.main(["record", str(tmp_path / "elsewhere")]) == 2
    assert one_line_error(capsys, "record").endswith("elsewhere: run folder not found")


def test_interrupt_keeps_the_checkpoint_and_says_how_to_resume(trained, tmp_path, capsys, monkeypatch):
    from fuzzyjax.cli import runner

    def interrupted(cfg, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "train", interrupted)
    assert cli.main(["train", str(trained[0]), "--set", f"output={tmp_path / 'my run'}"]) == 130
    assert (
        capsys.readouterr()
        .err.strip()
        .endswith("interrupted before the first checkpoint; start it again with the same command")
    )


def test_resume_by_run_folder_continues_a_moved_run_to_the_uninterrupted_model(trained, tmp_path, capsys):
    config, reference, _ = trained
    run = tmp_path / "run"
    from fuzzyjax.cli import runner

    real = runner._finetune
    with pytest.MonkeyPatch.context() as mp:

        def stop_after_first_piece(cfg, state, batch, ckpt_dir, config, progress, after_save):
            def stop(step):
                raise KeyboardInterrupt

            return real(cfg, state, batch, ckpt_dir, config, progress, stop)

        mp.setattr(runner, "_finetune", stop_after_first_piece)
        assert cli.main(["train", str(config), "--set", f"output={run}"]) == 130
    assert capsys.readouterr().err.strip().endswith(f"continue with: fuzzyjax train --resume {run}")
    moved = tmp_path / "elsewhere" / "moved run"
    moved.parent.mkdir()
    run.rename(moved)
    assert cli.main(["train", "--resume", str(moved)]) == 0
    assert "train: resuming" in capsys.readouterr().err
    assert json.loads((moved / "metrics.json").read_text()) == json.loads((reference / "metrics.json").read_text())
    assert yaml.safe_load((moved / "config.yaml").read_text())["output"] == str(moved)
    assert cli.main(["train", "--resume", str(moved)]) == 2
    assert "the run is finished" in one_line_error(capsys, "train")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train"], "give either CONFIG (a new run) or --resume RUN_DIR"),
        (["train", "CONFIG", "--resume", "RUN"], "give either CONFIG (a new run) or --resume RUN_DIR"),
        (["train", "--resume", "RUN", "--set", "seed=1"], "--set: a resumed run keeps the config saved in {run}"),
        (["train", "--resume", "nowhere"], "nowhere: run folder not found"),
    ],
)
def test_train_takes_a_config_or_a_run_folder_to_resume(argv, message, trained, capsys):
    argv = [str(trained[0]) if a == "CONFIG" else str(trained[1]) if a == "RUN" else a for a in argv]
    message = message.format(run=trained[1])
    assert cli.main(argv) == 2
    assert message in one_line_error(capsys, "train")


@pytest.mark.parametrize("command", ["train", "evaluate", "record"])
def test_help_explains_each_command(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main([command, "--help"])
    assert exit_.value.code == 0
    assert len(capsys.readouterr().out) > 300


def test_intervals_writes_its_table(data_path, tmp_path, capsys):
    config = tmp_path / "intervals.yaml"
    raw = yaml.safe_load((Path(__file__).parents[1] / "configs/intervals.yaml").read_text())
    raw["data"] = {"path": str(data_path), "simulate": SIMULATE}
    raw["fit"]["clustering"]["n_rules"] = 2
    raw["fit"]["finetune"].update(epochs=2, batch_size=64, steps_per_epoch=2)
    config.write_text(yaml.safe_dump(raw))
    out = tmp_path / "out"
    args = [
        "--set",
        "fractions=[0.5]",
        "--set",
        "seeds=1",
        "--set",
        "calibration_trials=0.67",
        "--set",
        f"output={out}",
        "--set",
        "models=[it2pfmbl_ls]",
    ]
    assert cli.main(["intervals", str(config), *args]) == 0
    assert "calibrated coverage" in capsys.readouterr().out
    assert (out / "intervals.csv").read_text().count("\n") == 2  # header + 1 model x 1 point
    assert (out / "band.png").stat().st_size > 0
    run = json.loads((out / "run.json").read_text())
    assert run["protocol"] == "intervals" and run["tables"] == ["intervals"]
    assert run["command"] == shlex.join(["fuzzyjax", "intervals", str(config), *args])
    assert "| it2pfmbl_ls | 0.5 | 1 |" in (out / "tables" / "intervals.md").read_text()


def _protocol_config(tmp_path, data_path, name: str) -> Path:
    """configs/NAME.yaml on the tiny trials, with 2 rules and 2 fine-tuning epochs."""
    raw = yaml.safe_load((Path(__file__).parents[1] / f"configs/{name}.yaml").read_text())
    raw["data"] = {"path": str(data_path), "simulate": SIMULATE}
    raw["fit"]["clustering"]["n_rules"] = 2
    raw["fit"]["finetune"].update(epochs=2, batch_size=64, steps_per_epoch=2)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_compare_and_sweep_feed_the_report(data_path, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the docs' markers name results/... relative to the working directory
    fixed = ["--set", "select=null", "--set", "models=[lkv_paper,it2pfmbl_ls]"]
    compare = ["compare", str(_protocol_config(tmp_path, data_path, "compare")), "--set", "seeds=2", *fixed]
    assert cli.main(compare) == 0
    assert "SRMSE per force axis" in capsys.readouterr().out
    out = tmp_path / "results" / "compare"
    with open(out / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    n_test = 6 - 1  # tiny trials: 6, one trains at fraction 0.1
    assert len(rows) == 2 * 2 * 2 * n_test  # models x conditions x seeds x test trials
    assert {r["model"] for r in rows} == {"lkv_paper", "it2pfmbl_ls"} and float(rows[0]["rmse"]) > 0
    assert (out / "error_map.png").stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert {"srmse_z_mean", "robust_srmse_x_std", "rrmse_deep_mean"} <= set(summary["lkv_paper"])
    sweep = ["sweep", str(_protocol_config(tmp_path, data_path, "fewshot")), "--set", "sweep.seeds=2"]
    sweep += ["--set", "sweep.select=null", "--set", "sweep.models=[lkv_paper]", "--set", "sweep.fractions=[0.5]"]
    assert cli.main(sweep) == 0
    with open(tmp_path / "results" / "fewshot" / "trials.csv") as f:
        assert len(list(csv.DictReader(f))) == 2 * 3  # seeds x test trials
    capsys.readouterr()

    doc = tmp_path / "docs" / "results.md"
    doc.parent.mkdir()
    names = [f"compare/{n}" for n in ("summary", "paired", "axes", "depth", "figures")] + ["fewshot/fewshot"]
    doc.write_text("".join(f"Prose.\n\n<!-- table: results/{n} -->\n<!-- end table -->\n\n" for n in names))
    assert cli.main(["report", str(doc)]) == 0
    text = doc.read_text()
    assert text.count("*Run: fuzzyjax ") == len(names) and "![" in text and "(../results/compare/error_map.png)" in text
    assert f"`{shlex.join(['fuzzyjax', *compare])}`" in text  # the provenance line names the command
    assert cli.main(["report", str(doc), "--check"]) == 0 and doc.read_text() == text
    capsys.readouterr()
    doc.write_text(text + "<!-- table: results/intervals/intervals -->\n<!-- end table -->\n")
    assert cli.main(["report", str(doc)]) == 2
    assert one_line_error(capsys, "report").endswith(
        "results/intervals: results not found; make them with `fuzzyjax intervals configs/intervals.yaml`"
    )


@pytest.mark.parametrize(
    "command",
    [
        ["simulate", SIMULATE, "--out", "BAD/data.npz"],
        ["record", "RUN", "--out", "BAD/t.rrd"],
        ["sweep", "FEWSHOT", "--set", "sweep.output=BAD/sweep"],
        ["compare", "COMPARE", "--set", "output=BAD/compare"],
    ],
)
def test_an_output_that_cannot_be_written_is_one_line_before_any_work(command, trained, data_path, tmp_path, capsys):
    from fuzzyjax import sim
    from fuzzyjax.cli import runner
    from fuzzyjax.force import protocols

    (tmp_path / "a file").write_text("")
    configs = {"FEWSHOT": "fewshot", "COMPARE": "compare"}
    argv = [
        str(_protocol_config(tmp_path, data_path, configs[a]))
        if a in configs
        else str(trained[1])
        if a == "RUN"
        else a.replace("BAD", str(tmp_path / "a file"))
        for a in command
    ]
    with pytest.MonkeyPatch.context() as mp:
        for module, name in ((sim, "simulate"), (runner, "load_split"), (protocols, "load_or_simulate")):
            mp.setattr(module, name, lambda *a, **k: pytest.fail("work started before the output was checked"))
        assert cli.main(argv) == 2
    line = one_line_error(capsys, command[0])
    assert f"{tmp_path / 'a file'} is not a folder" in line


def test_ctrl_c_during_simulate_is_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch):
    from fuzzyjax import sim

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim, "simulate", interrupted)
    assert cli.main(["simulate", SIMULATE, "--out", str(tmp_path / "data.npz")]) == 130
    assert capsys.readouterr().err.strip().splitlines() == ["fuzzyjax simulate: interrupted"]
    assert list(tmp_path.iterdir()) == []
