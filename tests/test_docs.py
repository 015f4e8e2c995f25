"""Every ```bash and ```python block of README.md and docs/*.md runs as written.

The rules (docs/architecture.md, "Code blocks in the docs"):

- ```bash and ```python blocks run; ```text (and any other fence) does not.
- The blocks of one page run in order, in one fresh folder, so a block may use what an earlier
  one wrote; the ```python blocks of a page share one namespace.
- The folder has ``../shared/data`` (the real data, when present) beside it and
  ``CONTACTLEARN_DATA`` set; a block that names ``shared/data`` or ``CONTACTLEARN_DATA`` is
  skipped when the data are absent, and so are the page's blocks after it.
- ``pip install ...`` and ``python -m pytest ...`` lines are not run (this is the installed
  environment, and these are the tests).
- A block that needs an optional extra that is not installed (``ModuleNotFoundError`` for
  cv2, torch, mujoco, rospy) is skipped, with the page's blocks after it.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import shared_data_dir

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUN = ("bash", "python")
NOT_RUN_LANGUAGES = ("text",)  # a block that cannot run as written (needs a robot, shows output)
NOT_RUN = re.compile(r"^\s*(\w+=\S*\s+)*(pip install|python -m pip install|python -m pytest)\b")
NEEDS_DATA = re.compile(r"shared/data|CONTACTLEARN_DATA")
EXTRAS = {"cv2", "torch", "mujoco", "rospy"}
_FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```\s*$", re.S | re.M)


@dataclass(frozen=True)
class Block:
    page: Path
    number: int
    language: str
    code: str
    line: int

    @property
    def id(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks(page: Path) -> list[Block]:
    text = page.read_text()
    return [
        Block(page, i, m.group(1), m.group(2), text.count("\n", 0, m.start()) + 1)
        for i, m in enumerate(m for m in _FENCE.finditer(text) if m.group(1) in RUN)
    ]


ALL = [block for page in PAGES for block in blocks(page)]


class _Page:
    """A page's folder, namespace and whether its remaining blocks are skipped (and why)."""

    def __init__(self, root: Path) -> None:
        self.folder = root / "work"
        self.folder.mkdir(parents=True)
        data = shared_data_dir()
        if data is not None:
            (root / "shared").mkdir()
            (root / "shared" / "data").symlink_to(data.resolve())
        self.namespace: dict = {"__name__": "__docs__"}
        self.skipped: str | None = None


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    made: dict[Path, _Page] = {}

    def page(path: Path) -> _Page:
        if path not in made:
            made[path] = _Page(tmp_path_factory.mktemp(path.stem))
        return made[path]

    return page


def _environment() -> dict[str, str]:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT / "src")}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"
    data = shared_data_dir()
    if data is not None:
        env["CONTACTLEARN_DATA"] = str(data.resolve())
    return env


def _runnable(code: str) -> str:
    return "\n".join(line for line in code.splitlines() if not NOT_RUN.match(line))


@pytest.mark.parametrize("block", ALL, ids=[b.id for b in ALL])
def test_code_block_runs_as_written(block: Block, pages, monkeypatch):
    page = pages(block.page)
    if page.skipped:
        pytest.skip(page.skipped)
    if NEEDS_DATA.search(block.code) and shared_data_dir() is None:
        page.skipped = f"needs the real data (../shared/data), absent; from {block.id} on"
        pytest.skip(page.skipped)
    code = _runnable(block.code)
    if block.language == "bash":
        run = subprocess.run(["bash", "-euo", "pipefail", "-c", code], cwd=page.folder, env=_environment(),
                             capture_output=True, text=True, check=False)  # fmt: skip
        assert run.returncode == 0, f"{block.id} exited {run.returncode}:\n{run.stderr[-3000:]}"
        return
    monkeypatch.chdir(page.folder)
    for key, value in _environment().items():
        monkeypatch.setenv(key, value)
    try:
        exec(compile(code, block.id, "exec"), page.namespace)
    except ModuleNotFoundError as error:
        if error.name not in EXTRAS:
            raise
        page.skipped = f"needs {error.name} (an optional extra), not installed; from {block.id} on"
        pytest.skip(page.skipped)


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_block_says_whether_it_runs(page):
    unlabelled = [
        f"{page.relative_to(ROOT)}:{page.read_text().count(chr(10), 0, m.start()) + 1} ```{m.group(1)}"
        for m in _FENCE.finditer(page.read_text())
        if m.group(1) not in RUN + NOT_RUN_LANGUAGES
    ]
    assert not unlabelled, f"fence these ```bash, ```python (run) or ```text (not run): {unlabelled}"


def test_the_rules_find_the_blocks(tmp_path):
    fence = "```"
    page = tmp_path / "page.md"
    page.write_text(
        f"a\n{fence}bash\necho 1\n{fence}\n{fence}text\nnot run\n{fence}\n{fence}python\nx = 1\n{fence}\n"
    )
    found = [(b.language, b.code, b.line) for b in blocks(page)]
    assert found == [("bash", "echo 1\n", 2), ("python", "x = 1\n", 8)]
    lines = "pip install '.[sim]'\ncontactlearn --help\nCONTACTLEARN_DATA=/d python -m pytest -q\n"
    assert _runnable(lines) == "contactlearn --help"
