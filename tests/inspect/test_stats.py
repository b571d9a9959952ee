"""``alfredfc stats``: every figure matches a count made independently from the output files."""

from __future__ import annotations

import json
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from helpers import VENDORED_JSON

from alfredfc.alfred.pairs import PLACEMENT_TASK_TYPES
from alfredfc.cli import main
from alfredfc.dataset.kinds import SAMPLE_KINDS
from alfredfc.inspect.text import text_stats, words


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _stats_json(argv, capsys) -> dict:
    assert main(argv + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_tokenisation_counts_words_not_punctuation_or_case():
    assert words("Put the TV's remote on the table, then... go!") == [
        "put",
        "the",
        "tv's",
        "remote",
        "on",
        "the",
        "table",
        "then",
        "go",
    ]
    stats = text_stats([["Pick up the mug.", "put mug down"], ["the Mug"]])
    assert (stats.image_pairs, stats.instructions, stats.total_words, stats.vocabulary) == (2, 3, 9, 6)
    assert stats.mean_words == pytest.approx(3.0)


def test_stats_match_counts_recomputed_from_the_files(built_dataset, capsys):
    stats = _stats_json(["stats", str(built_dataset)], capsys)
    pairs = _lines(built_dataset / "pairs.jsonl")
    texts = [i["text"] for p in pairs for i in p["instructions"]]
    tokens = [t for text in texts for t in re.findall(r"[a-z0-9']+", text.lower())]
    assert stats["text"]["image_pairs"] == len(pairs)
    assert stats["text"]["instructions"] == len(texts)
    assert stats["text"]["total_words"] == len(tokens)
    assert stats["text"]["vocabulary"] == len(set(tokens))
    iou = np.load(built_dataset / "regions" / "iou.npy")
    frame = np.load(built_dataset / "regions" / "frame.npy")
    pair_of_row = np.load(built_dataset / "regions" / "pair_index.npy")
    by_episode = {p["episode"]: p for p in pairs}
    for split_stats in stats["splits"]:
        split = split_stats["split"]
        samples = _lines(built_dataset / "samples" / f"{split}.jsonl")
        assert stats["samples_per_split"][split] == split_stats["samples"] == len(samples)
        assert split_stats["kinds"] == {k: sum(s["negative_kind"] == k for s in samples) for k in SAMPLE_KINDS}
        split_pairs = [by_episode[e] for e in {s["episode"] for s in samples}]
        assert split_stats["image_pairs"] == len(split_pairs)
        assert split_stats["object_types"] == dict(Counter(p["object_type"] for p in split_pairs))
        assert split_stats["receptacle_types"] == dict(Counter(p["receptacle_type"] for p in split_pairs))
        assert split_stats["mask_methods"] == dict(Counter(p["mask_method"] for p in split_pairs))
        rows = np.isin(pair_of_row, [p["pair_index"] for p in split_pairs])
        for code, name in enumerate(("target", "destination")):
            expected = np.histogram(iou[rows & (frame == code)], bins=np.linspace(0, 1, 11))[0]
            assert split_stats["iou_histograms"][name] == expected.tolist()
            per_image = Counter(
                int(n) for n in np.bincount(pair_of_row[rows & (frame == code)])[[p["pair_index"] for p in split_pairs]]
            )
            assert split_stats["regions_per_image"][name] == {str(k): v for k, v in per_image.items()}


def test_text_report_and_plots(built_dataset, tmp_path, capsys):
    assert main(["stats", str(built_dataset), "--plot", str(tmp_path / "plots")]) == 0
    report = capsys.readouterr().out
    assert "vocabulary size" in report and "[test]" in report and "candidate IoU histogram" in report
    charts = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert "samples_by_kind.png" in charts and len(charts) == 7
    assert all((tmp_path / "plots" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for name in charts)


def test_out_and_alfred_root_are_exclusive(built_dataset, capsys):
    assert main(["stats"]) == 2
    assert main(["stats", str(built_dataset), "--alfred-root", str(built_dataset)]) == 2


@pytest.mark.slow
@pytest.mark.needs_shared
def test_alfred_root_counts_the_goal_instructions_of_episodes_with_a_pair(shared_alfred, capsys):
    stats = _stats_json(["stats", "--alfred-root", str(shared_alfred)], capsys)
    # README of shared/alfred: 1034 + 46 + 30 pick_and_place_simple trajectories, 22 train ones have no pair
    assert stats["text"]["image_pairs"] == 1034 + 46 + 30 - 22
    assert stats["task_types"] == {"pick_and_place_simple": stats["text"]}
    from alfredfc.alfred.walk import walk_episodes

    kept = [s.traj_path for s in walk_episodes(shared_alfred, check_frames=False) if s.pair is not None]
    texts = [a["task_desc"] for path in kept for a in json.loads(path.read_text())["turk_annotations"]["anns"]]
    tokens = [t for text in texts for t in re.findall(r"[a-z0-9]+(?:'[a-z0-9]+)*", text.lower())]
    assert (stats["text"]["instructions"], stats["text"]["total_words"], stats["text"]["vocabulary"]) == (
        len(texts),
        len(tokens),
        len(set(tokens)),
    )


def test_alfred_root_stats_per_task_type(capsys):
    """The vendored real files: one pick-two episode gives two pairs, its instructions counted for each."""
    vendored = VENDORED_JSON
    six = ",".join(PLACEMENT_TASK_TYPES)
    stats = _stats_json(["stats", "--alfred-root", str(vendored), "--task-types", six], capsys)
    per_type = {t: s["image_pairs"] for t, s in stats["task_types"].items()}
    assert per_type == {
        "pick_and_place_simple": 5,
        "pick_two_obj_and_place": 2,
        "pick_and_place_with_movable_recep": 2,  # each Cup to its SinkBasin, one with its Spoon already in it
        "pick_heat_then_place_in_recep": 1,
        "pick_cool_then_place_in_recep": 1,
        "pick_clean_then_place_in_recep": 1,
    }
    two = next((vendored / "valid_seen").glob("pick_two_obj_and_place-*/*/traj_data.json"))
    assert stats["task_types"]["pick_two_obj_and_place"]["instructions"] == 2 * len(
        json.loads(two.read_text())["turk_annotations"]["anns"]
    )
    assert stats["text"]["image_pairs"] == 12
    assert main(["stats", "--alfred-root", str(vendored), "--task-types", six]) == 0
    assert "pick_heat_then_place_in_recep" in capsys.readouterr().out
