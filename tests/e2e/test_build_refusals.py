"""Faults of the build's own use: limits, the output folder, two writers, Ctrl-C, unreadable files: each a refusal
with one line and a non-zero exit, or a reject naming the file."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time

import pytest
from helpers import (
    assert_every_episode_accounted_for,
    augmented_traj,
    build_args,
    cli_environment,
    raw_frame,
)

from alfredfc.alfred.walk import walk_episodes
from alfredfc.cli import main
from alfredfc.dataset.format import WORK
from alfredfc.dataset.io import read_jsonl
from alfredfc.stages.outdir import output_lock

# ---------------------------------------------------------------- the build's own use: limits, --out, writers, Ctrl-C


@pytest.mark.parametrize("limit", ["0", "-1"])
def test_a_limit_below_one_is_refused(synth_root, tmp_path, capsys, limit):
    with pytest.raises(SystemExit) as exit_info:
        main(build_args(synth_root, tmp_path / "out", "--limit", limit))
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert error.startswith(f"alfredfc build: error: argument --limit: must be at least 1, got {limit} (")
    assert error.count("\n") == 1  # one line: the flag, the value, the range, the bound's reason
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_limit_lists_the_episodes_past_it(synth_root, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(build_args(synth_root, out, "--limit", "2", "--strict")) == 0  # past the limit is no fault
    assert_every_episode_accounted_for(synth_root, out, ("train", "valid_seen", "valid_unseen"))
    beyond = [r for r in read_jsonl(out / "rejects.jsonl") if r["reason"] == "beyond_limit"]
    assert len(beyond) == sum(s.status == "ok" for s in walk_episodes(synth_root)) - 2
    assert all("past --limit 2" in r["message"] for r in beyond)
    assert main(["validate", str(out)]) == 0


def test_out_naming_a_file_is_refused(synth_root, tmp_path, capsys):
    (tmp_path / "taken").write_text("mine")
    assert main(build_args(synth_root, tmp_path / "taken")) == 1
    assert (
        capsys.readouterr().err == f"alfredfc build: error: --out {tmp_path / 'taken'}: exists and is not a "
        "folder; choose another --out\n"
    )
    assert (tmp_path / "taken").read_text() == "mine"


@pytest.mark.slow
def test_one_writer_per_output_folder_and_a_killed_one_holds_no_lock(synth_root, tmp_path, capsys):
    out = tmp_path / "out"
    with output_lock(out):
        assert main(build_args(synth_root, out, "--limit", "1")) == 1
    assert "another alfredfc build or merge is writing into it" in capsys.readouterr().err
    assert list(out.iterdir()) == []  # the refused build wrote nothing
    holder = subprocess.run(
        [
            sys.executable,
            "-c",
            (
                "import os, signal, sys; from pathlib import Path; "
                "from alfredfc.stages.outdir import output_lock\n"
                "with output_lock(Path(sys.argv[1])): os.kill(os.getpid(), signal.SIGKILL)"
            ),
            str(out),
        ],
        env=cli_environment(),
    )
    assert holder.returncode == -signal.SIGKILL
    with output_lock(out):  # the OS dropped the dead holder's lock
        pass


@pytest.mark.slow
def test_ctrl_c_stops_a_build_without_a_traceback(synth_root, tmp_path):
    """The premise, pinned: the build hears Ctrl-C. A suite started as a background job of a non-interactive shell
    (`bash .ci/run &`) inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler, so the
    child installs Python's own before it runs the CLI."""
    out = tmp_path / "out"
    hear_ctrl_c = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "from alfredfc.cli import main; sys.exit(main())"
    )
    build = subprocess.Popen(
        [sys.executable, "-c", hear_ctrl_c, *build_args(synth_root, out)],
        env=cli_environment(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not (out / WORK / "build.json").exists() and build.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    build.send_signal(signal.SIGINT)
    _, error = build.communicate(timeout=120)
    assert build.returncode == 130, error
    assert "Traceback" not in error
    assert error.strip().splitlines()[-1] == "alfredfc build: interrupted; rerun the same command to resume"


SETPRIV = ("setpriv", "--bounding-set=-dac_override,-dac_read_search")


@pytest.mark.slow
def test_unreadable_files_are_rejects_naming_them(synth_root, tmp_path):
    """Permission faults, as root without its permission-override capabilities (root ignores mode 000)."""
    if shutil.which("setpriv") is None:
        pytest.skip("setpriv (util-linux) is not installed")
    root = tmp_path / "root"
    shutil.copytree(synth_root, root, symlinks=True)
    scans = [s for s in walk_episodes(root) if s.alfred_split == "train"][:6]
    locked = {
        0: scans[0].traj_path,
        1: scans[1].traj_path.parent / "raw_images",
        2: augmented_traj(scans[2]),
        3: scans[3].traj_path.parent / "instance_masks",
        4: raw_frame(scans[4], scans[4].pair.target_image_index),
    }
    reasons = {0: "unreadable", 1: "bad_frame", 2: "bad_replay", 3: "bad_instance_mask", 4: "bad_frame"}
    for path in locked.values():
        path.chmod(0)
    probe = subprocess.run(
        [*SETPRIV, sys.executable, "-c", "import sys; open(sys.argv[1], 'rb')", str(locked[0])], capture_output=True
    )
    if probe.returncode == 0:
        pytest.skip("the file stays readable without dac_override (not root, or a capability left)")
    out = tmp_path / "out"
    build = subprocess.run(
        [*SETPRIV, sys.executable, "-m", "alfredfc.cli", *build_args(root, out)],
        env=cli_environment(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    for path in locked.values():
        path.chmod(0o755)
    assert build.returncode == 0 and "Traceback" not in build.stderr, build.stderr
    rejects = {r["episode"]: r for r in read_jsonl(out / "rejects.jsonl")}
    for k, reason in reasons.items():
        line = rejects[scans[k].episode_id]
        assert line["reason"] == reason and "Permission denied" in line["message"], line
        assert str(locked[k]) in line["message"] or str(locked[k].parent) in line["message"], line
    assert_every_episode_accounted_for(root, out, ("train", "valid_seen", "valid_unseen"))
