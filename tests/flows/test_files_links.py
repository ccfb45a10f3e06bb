"""Links that open anywhere: carparam.links and the output file server (deployments.files)."""

from __future__ import annotations

import urllib.error
import urllib.request

import pytest

from carparam.links import ENV_BASE_URL, ENV_ROOT, link_url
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
