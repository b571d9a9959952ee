"""The architecture's promises that a user sees: the CLI's help and the light commands load no torch, and every
``regions.source`` of the registry loads a source that keeps the RegionSource contract. (The package layers
themselves are checked by ``lint-imports``, run by .ci/run.)"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from helpers import FIXTURES

from alfredfc.cli import DESCRIPTION
from alfredfc.dataset.format import FEATURE_DIM
from alfredfc.recipe.build import RegionsConfig
from alfredfc.recipe.detector import DetectorConfig
from alfredfc.region_sources import REGION_SOURCES, RegionSource

ALFRED_JSON = FIXTURES / "alfred-json"


def run_cli_in_fresh_python(argv: list[str]) -> dict:
    """``alfredfc.cli.main(argv)`` in a new interpreter: its exit code and whether torch / torchvision got imported."""
    code = (
        "import json, sys\nfrom alfredfc.cli import main\n"
        "try:\n    rc = main(sys.argv[1:])\nexcept SystemExit as exit:\n    rc = exit.code\n"
        "print(json.dumps({'rc': rc, 'torch': 'torch' in sys.modules,\n"
        "                  'torchvision': 'torchvision' in sys.modules}))"
    )
    result = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=300)
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["scan", "--alfred-root", str(ALFRED_JSON)], ["build", "--help"], ["train", "--help"]],
    ids=["help", "scan", "build-help", "train-help"],
)
def test_help_and_scan_load_no_torch(argv):
    outcome = run_cli_in_fresh_python(argv)
    assert outcome == {"rc": 0, "torch": False, "torchvision": False}


@pytest.mark.parametrize(
    "module",
    [
        "alfredfc.recipe.build",
        "alfredfc.recipe.detector",
        "alfredfc.training.recipe",
        "alfredfc.region_sources",
        "alfredfc.dataset.items",
        "alfredfc.export.schema",
    ],
)
def test_torch_free_modules_load_without_torch(module):
    """What pyproject's forbidden contract says, at run time too (it also sees what package __init__ files import)."""
    code = f"import sys, {module}; print('torch' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.stdout.strip() == "False", result.stderr


def test_the_description_says_what_alfredfc_does_in_plain_text(capsys):
    from alfredfc.cli import main

    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert " ".join(DESCRIPTION.split()) in text
    assert "``" not in text and "ALFRED-fc" in text and "train" in text


def test_every_region_source_loads_and_keeps_the_contract(tmp_path):
    frames = [np.full((96, 128, 3), 90, np.uint8), np.full((96, 128, 3), 160, np.uint8)]
    frames[0][20:60, 30:90] = 240
    config = DetectorConfig(
        random_init=True,
        backbone="resnet18",
        min_size=96,
        max_size=128,
        max_regions=5,
        score_threshold=0.0,
        rpn_post_nms_top_n=50,
    )
    assert {"fasterrcnn_resnet50_fpn", "oracle"} <= set(REGION_SOURCES)  # and every backend added since
    for key, entry in REGION_SOURCES.items():
        assert RegionsConfig(source=key).oracle is entry.oracle
        source = entry.load(config, [], tmp_path)
        assert isinstance(source, RegionSource)
        assert len(source.class_names) > 1
        detected = source.detect(frames)
        assert len(detected) == 2
        for regions in detected:
            assert len(regions.boxes) <= 5 and regions.features.shape == (len(regions.boxes), FEATURE_DIM)
            assert np.all(np.diff(regions.scores) <= 0)
        boxes = [np.array([[30, 20, 90, 60], [0, 0, 10, 10]], np.float32), np.zeros((0, 4), np.float32)]
        given = source.regions_for_boxes(frames, boxes, [np.array([1, 2]), np.zeros(0, np.int64)])
        assert np.array_equal(given[0].boxes, boxes[0]) and given[0].classes.tolist() == [1, 2]
        assert given[0].features.shape == (2, FEATURE_DIM) and given[0].scores.tolist() == [1.0, 1.0]
        assert len(given[1].boxes) == 0
        json.dumps(source.describe())  # the manifest's detector entry
