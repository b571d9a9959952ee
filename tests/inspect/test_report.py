"""``alfredfc report``: the page's sections, tables and embedded pictures; and, in headless Chromium (Debian's
``chromium``; skipped with the reason where it is not installed), the page of a build whose ALFRED files carry
markup and a script: every section there, every image decoded, no console error, the markup shown as text, nothing
run, a screenshot that is not blank (kept in the test's tmp folder for a person to look at)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from browser import find_chromium, open_page
from helpers import Page, build_args, decode_data_uri

from alfredfc.alfred.manifest import task_type_of
from alfredfc.cli import main
from alfredfc.dataset.format import load_contents
from alfredfc.inspect.coverage import coverage
from alfredfc.inspect.stats import dataset_stats
from alfredfc.recipe.published import COCO_CLASSES
from alfredfc.report.markup import SECTIONS
from alfredfc.report.sections import PAPER_TEXT

# what a crowd worker (or an attacker) may type: a script, an event handler, markup, entities
PLANTED = (
    'Put the <script>document.body.dataset.ran="script"</script> mug <img src=x '
    'onerror="document.body.dataset.ran=\'img\'"> on the <b>table</b> & "shelf"'
)
EVIL_FOLDER = "pick_and_place_simple-<b onclick=alert(1)>Evil-None-Box-1/trial_<img src=x onerror=alert(1)>"  # 1 /


def test_report_of_a_build(built_dataset, tmp_path, capsys):
    page_path = tmp_path / "report.html"
    assert main(["report", str(built_dataset), "--out", str(page_path)]) == 0
    assert f"wrote {page_path}" in capsys.readouterr().out
    text = page_path.read_text(encoding="utf-8")
    page = Page(text)
    assert page.sections == [key for key, _ in SECTIONS]
    assert page.scripts == 0 and "http://" not in text and "https://" not in text  # nothing to run, nothing to load
    assert any(m.get("http-equiv") == "Content-Security-Policy" for m in page.meta)
    images = [decode_data_uri(src) for src in page.images]
    assert all(image is not None and image.std() > 0 for image in images)
    stats = dataset_stats(load_contents(built_dataset))
    gallery = [image for image in images if image.shape[1] == 2 * 300 + 10]  # show's picture at scale 1
    assert len(gallery) == sum(count > 0 for split in stats.splits for count in split.kinds.values())  # 1 a kind
    words = " ".join(" ".join(page.text).split())
    assert words.count("no sample of kind") == sum(n == 0 for split in stats.splits for n in split.kinds.values())
    assert (
        f"image pairs {PAPER_TEXT.image_pairs} {stats.text.image_pairs} instructions {PAPER_TEXT.instructions} "
        f"{stats.text.instructions}"
    ) in words
    manifest = json.loads((built_dataset / "manifest.json").read_text())
    assert manifest["source"]["fingerprint"] in words and manifest["environment"]["cpu"] in words
    assert "target 20 20" in words  # detection: every target ground truth of the oracle build found
    # coverage: the demo's random-init head has COCO's class names, which name some of the synthetic types
    contents = load_contents(built_dataset)
    coco = coverage(
        [
            (task_type_of(p["episode"]), p["alfred_split"], p["object_type"], p["receptacle_type"])
            for p in contents.pairs
        ],
        COCO_CLASSES,
        "coco",
    )
    row = coco.task_types["all"]
    assert "classes (coco) can name" in words and f"all {row.pairs} {row.target / row.pairs:.1%}" in words


def test_report_refuses_what_is_not_a_build(tmp_path, capsys):
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r.html")]) == 1
    assert "not a finished alfredfc build" in capsys.readouterr().err
    assert not (tmp_path / "r.html").exists()


@pytest.fixture(scope="module")
def planted_build(synth_root, tmp_path_factory) -> Path:
    """A build of a copy of the synthetic root in which every instruction is ``PLANTED`` and one extra episode, in a
    folder named with markup, has a broken traj_data.json (a reject whose message names that folder)."""
    root = tmp_path_factory.mktemp("planted") / "alfred"
    shutil.copytree(synth_root, root)
    for path in root.rglob("traj_data.json"):
        data = json.loads(path.read_text())
        for annotation in data["turk_annotations"]["anns"]:
            annotation["task_desc"] = PLANTED
        path.write_text(json.dumps(data))
    evil = root / "full_2.1.0" / "train" / EVIL_FOLDER
    evil.mkdir(parents=True)
    (evil / "traj_data.json").write_text('{"task_type": "pick_and_place_simple", <script>alert(1)</script>')
    out = root.parent / "alfred-fc"
    assert main(build_args(root, out)) == 0
    return out


CHECKS = """(async () => {
  const images = [...document.images];
  const decoded = await Promise.all(images.map(i => i.decode().then(() => i.naturalWidth > 0, () => false)));
  return {sections: [...document.querySelectorAll("section")].map(s => s.id + ":" + s.querySelector("h2").innerText),
          images: images.length, decoded: decoded.filter(Boolean).length,
          ran: document.body.dataset.ran || null, scripts: document.scripts.length,
          text: document.body.innerText, bold: [...document.querySelectorAll("figcaption b")].map(b => b.innerText)};
})()"""


@pytest.mark.slow
def test_report_in_chromium(planted_build, tmp_path):
    chromium = find_chromium()
    if chromium is None:
        pytest.skip("no Chromium here: `apt-get install chromium` (Debian; .ci/run installs it where it can)")
    page_path = tmp_path / "report.html"
    assert main(["report", str(planted_build), "--out", str(page_path)]) == 0
    assert "<script>" not in page_path.read_text(encoding="utf-8")
    screenshot = tmp_path / "report.png"  # kept: pytest leaves the last runs' tmp folders for a person to look at
    value, console_errors, thrown = open_page(chromium, page_path.as_uri(), CHECKS, screenshot)
    assert [s.split(":")[0] for s in value["sections"]] == [key for key, _ in SECTIONS]
    assert [s.split(":", 1)[1] for s in value["sections"]] == [name for _, name in SECTIONS]
    assert value["images"] > 12 and value["decoded"] == value["images"]
    assert console_errors == [] and thrown == []
    assert value["ran"] is None and value["scripts"] == 0  # neither the planted script nor the handler ran
    assert PLANTED in value["text"]  # shown as the worker typed it, tags and all
    assert f"train/{EVIL_FOLDER}" in value["text"]  # the reject's folder names, as text
    assert set(value["bold"]) <= {"none", "region", "instruction", "both"}  # the planted <b> made no bold text
    image = cv2.imread(str(screenshot))
    assert image is not None and image.shape[1] == 1280 and image.shape[0] > 3000
    assert image.std() > 20 and len(np.unique(image.reshape(-1, 3), axis=0)) > 1000  # not blank: text and pictures
