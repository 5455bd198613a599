"""JupyterLab, the way users open the kit: the pinned environment's server lists and opens the notebooks.

Starts `python -m jupyterlab` of this interpreter on a free port of 127.0.0.1 (never another
interface) with a random token, asks its REST API (/api/contents) for the notebooks folder and
for one notebook, and stops it; every wait is bounded, and the server is killed if it will not stop.
"""
import json
import os
import secrets
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
START_TIMEOUT = 90.0   # s: a cold start on a loaded 2-core machine takes about 10 s


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def get(url: str, token: str, timeout: float = 10.0):
    req = urllib.request.Request(url, headers={"Authorization": f"token {token}"})
    with urllib.request.urlopen(req, timeout=timeout) as r:
        return r.status, json.loads(r.read().decode())


@pytest.fixture
def lab(tmp_path):
    port, token = free_port(), secrets.token_hex(16)
    env = {**os.environ, "JUPYTER_CONFIG_DIR": str(tmp_path / "config"), "JUPYTER_DATA_DIR": str(tmp_path / "data"),
           "JUPYTER_RUNTIME_DIR": str(tmp_path / "runtime"), "JUPYTERLAB_SETTINGS_DIR": str(tmp_path / "settings"),
           "JUPYTERLAB_WORKSPACES_DIR": str(tmp_path / "workspaces")}
    log = open(tmp_path / "lab.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "jupyterlab", "--no-browser", "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}",
         "--ServerApp.port_retries=0", f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={ROOT}",
         "--ServerApp.open_browser=False", "--LabApp.news_url=", "--LabApp.check_for_updates_class="
         "jupyterlab.NeverCheckForUpdate"] + (["--allow-root"] if os.geteuid() == 0 else []),
        stdout=log, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + START_TIMEOUT
        while True:
            if proc.poll() is not None:
                pytest.fail(f"jupyter lab exited with {proc.returncode}: {(tmp_path / 'lab.log').read_text()[-2000:]}")
            try:
                get(f"{base}/api/status", token, timeout=2.0)
                break
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                if time.monotonic() > deadline:
                    pytest.fail(f"jupyter lab did not answer within {START_TIMEOUT:.0f} s: "
                                f"{(tmp_path / 'lab.log').read_text()[-2000:]}")
                time.sleep(0.5)
        yield base, token
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


def test_jupyterlab_lists_every_notebook_and_opens_one(lab):
    base, token = lab
    assert len(NOTEBOOKS) >= 5
    status, listing = get(f"{base}/api/contents/notebooks?content=1", token)
    assert status == 200 and listing["type"] == "directory"
    listed = sorted(c["name"] for c in listing["content"] if c["type"] == "notebook")
    assert listed == NOTEBOOKS
    status, nb = get(f"{base}/api/contents/notebooks/{NOTEBOOKS[0]}", token)
    assert status == 200 and nb["type"] == "notebook" and nb["format"] == "json"
    cells = nb["content"]["cells"]
    assert cells and any("setup_notebook" in "".join(c["source"]) for c in cells if c["cell_type"] == "code")
    # the lab page itself is served (the front end the user sees), and a wrong token is refused
    req = urllib.request.Request(f"{base}/lab", headers={"Authorization": f"token {token}"})
    with urllib.request.urlopen(req, timeout=10) as r:
        assert r.status == 200 and b"jupyter" in r.read().lower()
    with pytest.raises(urllib.error.HTTPError) as e:
        get(f"{base}/api/contents/notebooks", "wrong" + token)
    assert e.value.code == 403
