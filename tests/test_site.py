"""The documentation site: docstring examples, the Sphinx build, its internal links, the guides' code.

- Every example in a docstring of the package runs as a doctest (``doctest`` on every module).
- ``make docs``' build (Sphinx, warnings as errors) succeeds, has every page, and every link
  from one page of the site to another, or to an anchor, leads somewhere (external links are not
  fetched).
- Every ``python`` and ``sh`` block of the guides runs, as ``tests/guides.py`` runs it, unless the
  guide marks it as not runnable with a reason.
"""

from __future__ import annotations

import doctest
import html.parser
import importlib
import importlib.util
import pkgutil
import subprocess
import sys
import urllib.parse
from pathlib import Path

import pytest

import membrane_nb

from . import guides

ROOT = Path(__file__).resolve().parent.parent
# __main__ runs the command line when imported
MODULES = ["membrane_nb"] + sorted(
    m.name for m in pkgutil.walk_packages(membrane_nb.__path__, "membrane_nb.") if not m.name.endswith("__main__")
)
# the public surface that the API reference documents: each has at least one example
WITH_EXAMPLES = (
    "membrane_nb.api.run",
    "membrane_nb.io.open_run",
    "membrane_nb.scene.load_scene",
    "membrane_nb.sweep.driver.run_sweep",
    "membrane_nb.stats.mean_sem",
    "membrane_nb.stats.power_law_fit",
    "membrane_nb.stats.traction_moments",
    "membrane_nb.stats.fit_order_parameter",
    "membrane_nb.units.convert",
    "membrane_nb.units.to_physical",
    "membrane_nb.theory.chain_velocity",
    "membrane_nb.theory.continuum_velocity",
)
PAGES = (
    "index",
    "tutorial",
    "scenes",
    "observables",
    "model",
    "reproduction",
    "sweeps",
    "speed_accuracy",
    "performance",
    "architecture",
    "testing",
    "CHANGELOG",
    "api",
    "_generated/cli",
    "examples",
)


def test_every_docstring_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # examples that write files write them here
    cuda = importlib.util.find_spec("numba_cuda") is not None  # membrane_nb.cuda needs it
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tested = set()
    for name in MODULES:
        if name.startswith("membrane_nb.cuda") and not cuda:
            continue
        for test in finder.find(importlib.import_module(name)):
            if test.examples:
                tested.add(test.name)
                runner.run(test)
    assert runner.failures == 0, f"{runner.failures} of {runner.tries} docstring examples failed (see above)"
    assert set(WITH_EXAMPLES) <= tested, sorted(set(WITH_EXAMPLES) - tested)


class _Links(html.parser.HTMLParser):
    """The ids and the internal hrefs of one HTML page."""

    def __init__(self):
        super().__init__()
        self.ids: set[str] = set()
        self.hrefs: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(a["id"])
        href = a.get("href")
        if tag == "a" and href and not urllib.parse.urlparse(href).scheme and not href.startswith("mailto:"):
            self.hrefs.append(href)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    pytest.importorskip("sphinx")
    out = tmp_path_factory.mktemp("site")
    p = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(ROOT / "docs"), str(out)],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    return out


def test_the_site_has_every_page_and_the_api_reference(site):
    for page in PAGES:
        assert (site / f"{page}.html").is_file(), page
    api = (site / "api.html").read_text()
    for name in ("membrane_nb.run", "membrane_nb.open_run", "membrane_nb.load_scene", "membrane_nb.Ensemble"):
        assert f'id="{name}"' in api, name
    for name in ("run_sweep", "traction_moments", "to_physical", "chain_velocity", "RunParams", "RunResult"):
        assert name in api, name
    index = (site / "index.html").read_text()
    assert 'id="quick-start"' in index and 'id="using-it"' in index  # the README
    assert "where the kernels run" in (site / "scenes.html").read_text()  # the generated key reference
    cli = (site / "_generated" / "cli.html").read_text()
    assert "membrane-nb sweep" in cli and "--checkpoint-every" in cli  # every command's --help


def test_every_internal_link_of_the_site_resolves(site):
    pages = {p: _parse(p) for p in site.rglob("*.html")}
    broken = []
    for page, links in pages.items():
        for href in links.hrefs:
            url = urllib.parse.urlparse(href)
            target = (page.parent / urllib.parse.unquote(url.path)).resolve() if url.path else page
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                broken.append(f"{page.relative_to(site)}: {href} (no such file)")
            elif url.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else _parse(target).ids
                if url.fragment not in ids:
                    broken.append(f"{page.relative_to(site)}: {href} (no such anchor)")
    assert not broken, "\n".join(broken)


def _parse(path: Path) -> _Links:
    p = _Links()
    p.feed(path.read_text(errors="replace"))
    return p


@pytest.mark.parametrize("page", guides.PAGES)
def test_the_guides_code_blocks_run(page):
    problems = guides.run_page(page, log=lambda line: None)
    assert not problems, "\n".join(f"{b.where} ({b.lang}): {why}" for b, why in problems)
