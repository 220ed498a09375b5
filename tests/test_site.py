"""The documentation site: docstring examples, the Sphinx build, its internal links, the guides' code.

- Every example in a docstring of the package runs as a doctest (``doctest`` on every module).
- ``make docs``' build (Sphinx, warnings as errors) succeeds, has every page, and every link
  from one page of the site to another, or to an anchor, leads somewhere (external links are not
  fetched).
- Every example of docs/examples has a page that shows it executed (myst-nb, on the small inputs
  the build makes): its printed output, and its figures as images.
- Every file name in the prose of a page (``params.py``, ``sweeps/tiny.yaml``, in backticks or
  not) names a file of the repository, one that a command of the page writes, or one of the short
  list ``NOT_IN_THE_REPOSITORY`` (each with its reason): no page cites a file a reader cannot open.
- Every ``python`` and ``sh`` block of the guides runs, as ``tests/guides.py`` runs it, unless the
  guide marks it as not runnable with a reason.
"""

from __future__ import annotations

import doctest
import fnmatch
import html.parser
import importlib
import importlib.util
import pkgutil
import re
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
    "reading",
    "cli_tools",
    "speed_accuracy",
    "performance",
    "architecture",
    "testing",
    "CHANGELOG",
    "api",
    "_generated/cli",
    "examples",
    "examples/sweep_analysis",
    "examples/finite_size",
    "examples/reproduction_numbers",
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
    for name in ("sphinx", "myst_nb", "jupytext", "ipykernel"):  # the "docs" extra
        pytest.importorskip(name)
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


# what each example prints, as the site's page must show it
EXAMPLE_OUTPUT = {
    "sweep_analysis": "selected point:",
    "finite_size": "s = c / N with c = ",
    "reproduction_numbers": "fig5 t = 100: C_vv along Y",
}


def test_the_site_shows_every_example_executed_with_its_figures(site):
    examples = sorted(p for p in (ROOT / "docs" / "examples").glob("*.py") if not p.name.startswith("_"))
    assert sorted(EXAMPLE_OUTPUT) == [p.stem for p in examples]
    for script in examples:
        page = site / "examples" / f"{script.stem}.html"
        text = page.read_text()
        assert "cell_output" in text and EXAMPLE_OUTPUT[script.stem] in text, f"{page.name}: not executed"
        images = re.findall(r'<img [^>]*src="([^"]+\.png)"', text)
        draws = "matplotlib" in script.read_text()
        assert bool(images) == draws, f"{page.name}: {len(images)} figures"
        for src in images:
            assert (page.parent / src).stat().st_size > 1000, src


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


# Names a page's prose may give although no such file is in the repository. A key with a "/" is
# matched (fnmatch) against the whole name, one without against its last part, so "sweep.nc"
# covers tiny/sweep.nc and DIR/sweep.nc.
NOT_IN_THE_REPOSITORY = {
    "out/demo.nc": "written by `make demo`, as the README says",
    "out/reproduction_numbers.txt": "written by `make reproduce` (docs/reproduction.md says so)",
    "out/mutants.json": "written by `make mutants` (docs/testing.md says so)",
    "docs/_build/html/index.html": "the site that `make docs` builds",
    "sweep.nc": "written by `membrane-nb sweep ... -o DIR` into DIR, whatever the folder is called",
    "sweep.zarr": "written by `membrane-nb sweep ... -o DIR --format zarr` into DIR",
    "point-*.nc": "the point files `membrane-nb sweep ... -o DIR` writes into DIR",
    "tiny_rows0-4_row_velocity_t4.png": "docs/sweeps.md's example of the names `membrane-nb figures` gives",
    "RUN.nc": "a placeholder for the reader's run file, as the command-line help writes one",
    "SWEEP.yaml": "a placeholder for the reader's sweep file, as the command-line help writes one",
}
# a file name: a path of word characters, dots and dashes (globs allowed) ending in a known suffix
FILE_NAME = re.compile(
    r"(?<![\w./~-])(/?(?:[\w.~-]+/)*[\w*-][\w.*-]*"
    r"\.(?:md|rst|py|ipynb|yaml|yml|toml|json|cfg|ini|txt|csv|nc|zarr|npz|png|gif|mp4|html|sh))(?![\w/-])"
)


def _repository_files() -> list[str]:
    """Every file and folder of the checkout, relative to its root (tracked, or new and not ignored)."""
    p = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if p.returncode == 0:
        files = set(p.stdout.splitlines())
    else:  # not a git checkout: every file but the ignored folders
        skip = {".git", ".venv", "out", "_build", "build", "dist", "__pycache__", ".pytest_cache", ".ruff_cache"}
        files = {
            f.relative_to(ROOT).as_posix()
            for f in ROOT.rglob("*")
            if f.is_file() and not skip & set(f.relative_to(ROOT).parts)
        }
    return sorted(files | {str(Path(f).parent.as_posix()) for f in files})  # with their folders (Zarr stores)


def prose_file_names(page: Path) -> tuple[list[tuple[int, str, str]], str]:
    """The file names of ``page``'s prose as (line, name, the line), and the text of its code.

    Code is what the reader does not read as prose: fenced blocks, and HTML comments such as
    ``<!-- as file: ldm.yaml -->``, which write a file.
    """
    names, code, fence = [], [], None
    for i, line in enumerate(page.read_text().splitlines(), 1):
        stripped = line.lstrip()
        if fence is None and stripped.startswith(("```", "~~~")):
            fence = stripped[:3]
        elif fence is not None and stripped.startswith(fence):
            fence = None
        elif fence is not None or stripped.startswith("<!--"):
            code.append(line)
        else:
            names += [(i, m.group(1), line) for m in FILE_NAME.finditer(line)]
    return names, "\n".join(code)


def _file_name_problem(page: Path, name: str, line: str, code: str, files: list[str]) -> str | None:
    """Why ``name``, given in ``line`` of ``page``'s prose, names no file a reader can open; None if it does."""
    if name.startswith(("/", "~")):
        return "an absolute path: a file of this machine, not of the repository"
    for base in (page.parent, ROOT):
        target = (base / name).resolve()
        # a file of the repository: tracked, not merely present here (out/ exists only after make reproduce)
        if target.is_relative_to(ROOT) and (target == ROOT or target.relative_to(ROOT).as_posix() in files):
            return None
    if any(fnmatch.fnmatchcase(f, name) or fnmatch.fnmatchcase(f, "*/" + name) for f in files):
        return None  # a file of the repository, given with the end of its path (params.py, kernels/bonds.py)
    if re.search(rf"(?<![\w./-]){re.escape(name)}(?![\w-])", code):
        return None  # written or used by the page's own commands (-o ldm.nc, <!-- as file: ldm.yaml -->)
    if re.search(rf"(?:-o|--output)\s+{re.escape(name)}(?![\w-])", line):
        return None  # the output of the command the prose shows (membrane-nb movie RUN.nc -o sheet.gif)
    if any(fnmatch.fnmatchcase(name if "/" in key else name.rsplit("/", 1)[-1], key) for key in NOT_IN_THE_REPOSITORY):
        return None
    return "no such file in the repository, and no command of the page writes it"


# the pages of the site with prose of their own; CHANGELOG.md is a history, which names files as they
# were called then and the reader's files of earlier tutorials
PROSE_PAGES = ("README.md",) + tuple(
    p.relative_to(ROOT).as_posix() for p in sorted((ROOT / "docs").glob("*.md")) if p.name != "CHANGELOG.md"
)


def test_every_file_name_in_the_pages_prose_exists():
    files = _repository_files()
    problems = []
    for rel in PROSE_PAGES:
        page = ROOT / rel
        names, code = prose_file_names(page)
        for i, name, line in names:
            why = _file_name_problem(page, name, line, code, files)
            if why:
                problems.append(f"{rel}:{i}: {name}: {why}")
    assert not problems, "\n".join(problems)


def test_the_prose_file_name_check_catches_a_missing_file(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "As `MODEL.md` and seed/paper.txt say, `params.py` and sweeps/tiny.yaml hold it.\n"
        "<!-- as file: mine.yaml -->\n```yaml\nmodel: {N: 8}\n```\n"
        "`membrane-nb run mine.yaml -o mine.nc`, `membrane-nb movie mine.nc -o sheet.gif`, DIR/sweep.nc, other.yaml.\n"
        f"Outside: ../shared/MODEL.md and `{ROOT}/README.md`; inside: ../{ROOT.name}/README.md.\n"
    )
    names, code = prose_file_names(page)
    files = _repository_files()
    missing = [name for _, name, line in names if _file_name_problem(page, name, line, code, files)]
    assert missing == ["MODEL.md", "seed/paper.txt", "other.yaml", "../shared/MODEL.md", f"{ROOT}/README.md"], missing


@pytest.mark.parametrize("page", guides.PAGES)
def test_the_guides_code_blocks_run(page):
    problems = guides.run_page(page, log=lambda line: None)
    assert not problems, "\n".join(f"{b.where} ({b.lang}): {why}" for b, why in problems)
