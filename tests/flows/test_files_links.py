"""Links that open anywhere: carparam.runs.links and the output file server (deployments.files)."""

from __future__ import annotations

import urllib.error
import urllib.request
from html.parser import HTMLParser

import pytest

from carparam.runs.links import ENV_BASE_URL, ENV_ROOT, link_url
from deployments.files import FileServer


def test_link_under_the_served_root_is_http_else_file_uri(tmp_path):
    root = tmp_path / "out"
    f = root / "f3-ref" / "artefacts" / "tyre" / "front fy__ab.png"
    env = {ENV_BASE_URL: "http://127.0.0.1:4280/", ENV_ROOT: str(root)}
    assert link_url(f, env) == "http://127.0.0.1:4280/f3-ref/artefacts/tyre/front%20fy__ab.png"
    assert link_url(tmp_path / "elsewhere.png", env) == (tmp_path / "elsewhere.png").resolve().as_uri()
    assert link_url(f, {}) == f.resolve().as_uri()


def test_file_server_binds_loopback_serves_the_root_and_nothing_outside(tmp_path):
    root = tmp_path / "out"
    (root / "c").mkdir(parents=True)
    (root / "c" / "report.html").write_text("<h1>report</h1>")
    (tmp_path / "secret.txt").write_text("not served")
    srv = FileServer(root, port=0).start()
    try:
        assert srv.httpd.server_address[0] == "127.0.0.1"
        env = srv.environment()
        url = link_url(root / "c" / "report.html", env)
        assert url.startswith(srv.base_url)
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.read() == b"<h1>report</h1>"
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(srv.base_url + "../secret.txt", timeout=10)
        with pytest.raises(urllib.error.HTTPError) as exc:  # read-only
            urllib.request.urlopen(urllib.request.Request(url, data=b"x", method="POST"), timeout=10)
        assert exc.value.code in (405, 501)
    finally:
        srv.stop()


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.found: list[str] = []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("href", "src") and v and not v.startswith(("#", "data:")):
                self.found.append(v)


def _crawl(url: str) -> list[str]:
    """Every link of the HTML page at ``url``, made absolute, that does not answer 200."""
    from urllib.parse import urljoin

    with urllib.request.urlopen(url, timeout=10) as r:
        parser = _Links()
        parser.feed(r.read().decode())
    assert parser.found, url
    bad = []
    for link in parser.found:
        target = urljoin(url, link)
        try:
            with urllib.request.urlopen(target, timeout=10) as r:
                ok = r.status == 200
        except urllib.error.HTTPError:
            ok = False
        if not ok:
            bad.append(target)
    return bad


def test_every_link_of_every_retained_runs_report_resolves_on_the_file_server(tmp_path, monkeypatch):
    """Three committed runs (each with a figure and a table of its own): the summary's report link,
    and every link of each retained run's report, read as the run's own copy and as the stable name."""
    import re

    from carparam.runs.artefacts import ArtefactStore
    from carparam.runs.commit import publish_run
    from carparam.runs.diff import read_previous_run

    root = tmp_path / "out"
    out = root / "c"
    srv = FileServer(root, port=0).start()
    try:
        for k, v in srv.environment().items():
            monkeypatch.setenv(k, v)
        store = ArtefactStore(out)
        png = (
            b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x00\x01\x00\x00\x00\x01\x08\x06\x00\x00\x00\x1f\x15\xc4\x89"
            b"\x00\x00\x00\rIDATx\x9cc\xf8\x0f\x00\x00\x01\x01\x00\x05\x18\xd8N\x00\x00\x00\x00IEND\xaeB`\x82"
        )
        summaries = []
        for i in range(3):
            arte = {
                "figure:mass": store.write_bytes("static", "mass", "png", png + bytes([i]), inputs={"i": i}),
                "parameters": store.write_json("static", "parameters", {"i": i}, inputs={"i": i}),
            }
            run = publish_run(
                out,
                car="c",
                inputs={"vehicle_xml": f"{i:064d}"},
                code_version="v",
                stages={"static": {"total_mass": {"value": 600.0 + i, "unit": "kg"}}},
                extra={"artefacts": {"static": arte}},
                previous=read_previous_run(out),
                run_name=f"c run {i}",
            )
            summaries.append(link_url(run["report"]))  # the summary's "[HTML report](...)" link
        for url in summaries:  # each run's own report (3 retained)
            assert re.search(r"/c/runs/[^/]+/report\.html$", url), url
            assert _crawl(url) == [], url
        assert _crawl(srv.base_url.rstrip("/") + "/c/report.html") == []  # the stable name: the current run
    finally:
        srv.stop()
