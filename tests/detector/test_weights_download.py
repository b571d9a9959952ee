"""``alfredfc weights download`` against a real HTTP server on 127.0.0.1 (threaded, with Range support): the
progress bar, an interrupted transfer resumed, a wrong hash refused, offline, and the build's error naming it."""

from __future__ import annotations

import hashlib
import http.server
import os
import re
import threading
from pathlib import Path

import pytest

from alfredfc.cli import main
from alfredfc.detector.download import URL_ENV, download, partial_path, published_hash_prefix
from alfredfc.detector.weights import COCO_WEIGHTS, coco_hub_path
from alfredfc.errors import WeightsDownloadError

PAYLOAD = os.urandom(300_000)
PREFIX = hashlib.sha256(PAYLOAD).hexdigest()[:8]


class Server(http.server.ThreadingHTTPServer):
    """Serves ``payload`` at every path; honours ``Range: bytes=N-``; ``cut`` breaks the next transfer off after
    that many bytes (the Content-Length still announces all of them). ``ranges`` records each request's Range."""

    daemon_threads = True

    def __init__(self, payload: bytes):
        super().__init__(("127.0.0.1", 0), Handler)
        self.payload, self.cut, self.ranges = payload, None, []

    def url(self, name: str) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}/{name}"


class Handler(http.server.BaseHTTPRequestHandler):
    def do_GET(self):
        payload, asked = self.server.payload, self.headers.get("Range")
        self.server.ranges.append(asked)
        start = int(re.fullmatch(r"bytes=(\d+)-", asked).group(1)) if asked else 0
        if start >= len(payload) and asked:
            self.send_response(416)
            self.end_headers()
            return
        self.send_response(206 if asked else 200)
        if asked:
            self.send_header("Content-Range", f"bytes {start}-{len(payload) - 1}/{len(payload)}")
        self.send_header("Content-Length", str(len(payload) - start))
        self.end_headers()
        body = payload[start:]
        if self.server.cut is not None:
            body, self.server.cut = body[: self.server.cut], None
            self.wfile.write(body)
            self.wfile.flush()
            self.close_connection = True
            return
        self.wfile.write(body)

    def log_message(self, *args):
        pass


@pytest.fixture
def server():
    with Server(PAYLOAD) as httpd:
        thread = threading.Thread(target=httpd.serve_forever, daemon=True)
        thread.start()
        yield httpd
        httpd.shutdown()


def test_the_hash_prefix_is_torchvisions_own():
    assert COCO_WEIGHTS.url.endswith("/fasterrcnn_resnet50_fpn_coco-258fb6c6.pth")
    assert published_hash_prefix(COCO_WEIGHTS.url) == "258fb6c6"
    with pytest.raises(WeightsDownloadError, match="no hash prefix"):
        published_hash_prefix("http://127.0.0.1/weights.pth")


def test_download_resumes_an_interrupted_transfer_and_checks_the_hash(server, tmp_path, capsys):
    dest = tmp_path / "cache" / f"weights-{PREFIX}.pth"
    server.cut = 100_000
    with pytest.raises(WeightsDownloadError, match="rerun the same command to resume"):
        download(server.url(dest.name), dest, PREFIX)
    assert not dest.exists() and partial_path(dest).stat().st_size == 100_000
    assert download(server.url(dest.name), dest, PREFIX) == dest
    assert server.ranges == [None, "bytes=100000-"]  # the second request asked only for the rest
    assert dest.read_bytes() == PAYLOAD and not partial_path(dest).exists()
    assert "293k/293k" in capsys.readouterr().err.replace(" ", "")  # tqdm's bar, in KiB, ran to the end

    # a partial file that already holds everything: the server says 416, the hash decides
    dest.rename(partial_path(dest))
    assert download(server.url(dest.name), dest, PREFIX) == dest and server.ranges[-1] == "bytes=300000-"


def test_a_wrong_hash_is_refused_and_the_file_deleted(server, tmp_path):
    dest = tmp_path / "weights.pth"
    with pytest.raises(WeightsDownloadError, match="does not start with the published prefix 00000000.*deleted"):
        download(server.url("weights-00000000.pth"), dest, "00000000", progress=False)
    assert not dest.exists() and not partial_path(dest).exists()


def test_cli_fetches_into_the_torch_hub_cache_with_torchvisions_hash(server, tmp_path, monkeypatch, capsys):
    """The command takes torchvision's file name and hash; this server's bytes are not that file, so it resumes an
    interrupted transfer and then refuses what it got."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    dest = coco_hub_path()
    server.cut = 50_000
    argv = ["weights", "download", "--url", server.url(dest.name)]
    assert main(argv) == 1
    assert "rerun the same command to resume" in capsys.readouterr().err
    assert partial_path(dest).stat().st_size == 50_000
    assert main(argv) == 1
    error = capsys.readouterr().err
    assert server.ranges == [None, "bytes=50000-"]
    assert "does not start with the published prefix 258fb6c6" in error and "deleted and not used" in error
    assert not dest.exists() and not partial_path(dest).exists()

    # the environment variable is the same override
    monkeypatch.setenv(URL_ENV, server.url(dest.name))
    assert main(["weights", "download", "--no-progress"]) == 1
    assert server.ranges[-1] is None

    # a file already in the cache is checked, never replaced silently
    dest.write_bytes(PAYLOAD)
    assert main(argv) == 1
    assert "already there, but its sha256 does not start with the published 258fb6c6" in capsys.readouterr().err


def test_cli_offline_says_what_failed(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    with Server(PAYLOAD) as closed:
        url = closed.url("fasterrcnn_resnet50_fpn_coco-258fb6c6.pth")  # bound, then closed: nothing listens
    assert main(["weights", "download", "--url", url]) == 1
    error = capsys.readouterr().err
    assert "cannot connect" in error and "offline" in error and f"put it at {coco_hub_path()}" in error


def test_cli_needs_nothing_for_a_recipe_without_hub_weights(tmp_path, monkeypatch, capsys):
    from alfredfc.paths import RECIPES_DIR

    monkeypatch.setenv(URL_ENV, "http://127.0.0.1:9/never-asked")
    assert main(["weights", "download", "--recipe", str(RECIPES_DIR / "demo.toml")]) == 0
    assert "no weights to download" in capsys.readouterr().out
    assert main(["weights", "download", "--set", f"detector.weights='{tmp_path / 'mine.pth'}'"]) == 0
    assert "nothing to download" in capsys.readouterr().out
    assert main(["weights", "download", "--set", "detector.backbone='resnet18'"]) == 1
    assert "resnet50 only" in capsys.readouterr().err


def test_the_builds_missing_weights_error_names_the_command(tmp_path, monkeypatch):
    from alfredfc.detector.weights import resolve_weights
    from alfredfc.errors import DetectorWeightsError

    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    with pytest.raises(DetectorWeightsError, match="run `alfredfc weights download`"):
        resolve_weights(None, None, False)


def test_cli_fetches_a_published_file_records_its_sha256_and_pins_it(server, tmp_path, monkeypatch, capsys):
    """MOCA's file (no published hash): resumed, its sha256 printed and recorded, checked on every later run; the
    build's moca preset then finds it."""
    from alfredfc.detector.download import recorded_sha256
    from alfredfc.detector.weights import hub_checkpoint, resolve_weights
    from alfredfc.errors import DetectorWeightsError

    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    dest, digest = hub_checkpoint("weight_maskrcnn.pt"), hashlib.sha256(PAYLOAD).hexdigest()
    argv = ["weights", "download", "moca", "--url", server.url("weight_maskrcnn.pt")]
    server.cut = 70_000
    assert main(argv) == 1
    assert "rerun the same command to resume" in capsys.readouterr().err
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert server.ranges == [None, "bytes=70000-"] and dest.read_bytes() == PAYLOAD
    assert f"sha256 {digest}" in printed and f"pin it with --sha256 {digest}" in printed
    assert recorded_sha256(dest).read_text() == f"{digest}  weight_maskrcnn.pt\n"
    assert main(argv) == 0 and server.ranges == [None, "bytes=70000-"]  # there and as recorded: not fetched again
    with pytest.raises(DetectorWeightsError, match=f"{dest}: not a torch state dict"):
        resolve_weights(None, Path("moca"), False)  # the preset finds the downloaded file

    dest.write_bytes(b"changed")
    assert main(argv) == 1
    assert f"does not start with the recorded {digest}" in capsys.readouterr().err

    # a pinned hash: what arrives must have it, else it is deleted
    dest.unlink()
    recorded_sha256(dest).unlink()
    assert main([*argv, "--sha256", "00000000", "--no-progress"]) == 1
    assert "does not start with the pinned (--sha256) prefix 00000000" in capsys.readouterr().err
    assert not dest.exists() and not partial_path(dest).exists()
    assert main([*argv, "--sha256", digest[:12].upper(), "--no-progress"]) == 0
    assert "pin it with" not in capsys.readouterr().out and dest.read_bytes() == PAYLOAD


def test_the_recipe_of_a_published_preset_downloads_that_file(server, tmp_path, monkeypatch, capsys):
    from alfredfc.paths import RECIPES_DIR

    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    recipe = RECIPES_DIR / "alfred-fc-alfred-detector.toml"
    assert main(["weights", "download", "--recipe", str(recipe), "--url", server.url("x"), "--no-progress"]) == 0
    assert "weight_maskrcnn.pt: sha256" in capsys.readouterr().out


def test_download_help_names_every_published_file(capsys):
    with pytest.raises(SystemExit):
        main(["weights", "download", "--help"])
    out = capsys.readouterr().out
    assert all(name in out for name in ("coco", "moca", "alfworld-objects"))
