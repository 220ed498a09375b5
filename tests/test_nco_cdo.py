"""docs/cli_tools.md, run as a reader would paste it: every NCO and CDO command of the page.

The page's blocks run in order in one folder (``tests/guides.py``'s set-up: ``.venv`` and
``sweeps/`` as in a checkout), ``sh`` lines through bash, ``python`` blocks in one namespace (they
check the tools' numbers against xarray's), ``yaml`` blocks marked ``as file`` written. The section
"Files for the examples" runs first, the NCO sections need NCO (``ncks``), the CDO section CDO and
NCO (its export is made with NCO); without them those tests are skipped with the reason (Debian:
``apt-get install nco cdo``). The one block marked not run, the Zarr URL, runs where NCO's netCDF-C
reads Zarr strings (4.9.1 or later).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from . import guides

PAGE = "docs/cli_tools.md"
SETUP = "Files for the examples"
NCO_SECTIONS = ("NCO on a run file", "NCO on a sweep")
CDO_SECTIONS = ("CDO",)
ZARR_URL = "needs netCDF-C 4.9.1"  # the start of the reason of the block that runs only there
NCO = shutil.which("ncks") is not None and all(shutil.which(t) for t in ("ncwa", "ncap2", "ncpdq", "ncra"))
CDO = shutil.which("cdo") is not None
NEEDS_NCO = pytest.mark.skipif(not NCO, reason="NCO is not installed (Debian: apt-get install nco)")
NEEDS_CDO = pytest.mark.skipif(
    not (CDO and NCO), reason="CDO, and NCO for its export, are not installed (Debian: apt-get install cdo nco)"
)


def sections() -> dict[str, list[guides.Block]]:
    """The page's code blocks under each of its ``##`` headings, in order."""
    lines = (guides.ROOT / PAGE).read_text().splitlines()
    heading_at = [(i + 1, m.group(1)) for i, line in enumerate(lines) if (m := re.match(r"^## (.+)$", line))]
    out: dict[str, list[guides.Block]] = {}
    for b in guides.blocks(PAGE):
        heading = [h for at, h in heading_at if at < b.line]
        out.setdefault(heading[-1] if heading else "", []).append(b)
    return out


def run_blocks(blocks: list[guides.Block], work: Path, namespace: dict, run_marked=()) -> list[str]:
    """Run ``blocks`` in ``work`` as tests/guides.py does; the problems, one line each.

    A block marked not run is left out unless its reason starts with one of ``run_marked``.
    """
    env = guides.user_env()
    problems = []
    cwd = os.getcwd()
    os.chdir(work)
    try:
        for b in blocks:
            if b.mark == "not run" and not b.arg.startswith(tuple(run_marked) or ("\0",)):
                continue
            try:
                guides.run_block(b, namespace, env, timeout=600)
            except Exception as exc:
                problems.append(f"{b.where} ({b.lang}): {type(exc).__name__}: {exc}")
    finally:
        os.chdir(cwd)
    return problems


@pytest.fixture(scope="module")
def work():
    """The page's folder with its example files (a run, a copy, a sweep, a store, a tree) written."""
    if not (NCO or CDO):
        pytest.skip("neither NCO nor CDO is installed (Debian: apt-get install nco cdo)")
    d = guides._workdir()
    try:
        problems = run_blocks(sections()[SETUP], d, {})
        assert not problems, "\n".join(problems)
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(scope="module")
def nco_run(work):
    """The NCO sections run once (the CDO section reads their exports): (namespace, problems)."""
    if not NCO:
        pytest.skip("NCO is not installed (Debian: apt-get install nco)")
    namespace: dict = {"__name__": "__guide__"}
    problems = run_blocks([b for s in NCO_SECTIONS for b in sections()[s]], work, namespace)
    return namespace, problems


def _netcdf_c_of_nco() -> tuple[int, ...]:
    """The version of the netCDF-C library NCO is linked to (``ncks -r``: "Linked to netCDF library version ...")."""
    p = subprocess.run(["ncks", "-r"], capture_output=True, text=True)
    m = re.search(r"netCDF library version (\d+)\.(\d+)\.(\d+)", p.stdout + p.stderr, re.I)
    return tuple(int(x) for x in m.groups()) if m else (0, 0, 0)


@NEEDS_NCO
def test_the_nco_commands_of_the_page_run_and_give_xarray_s_numbers(nco_run):
    _, problems = nco_run
    assert not problems, "\n".join(problems)


@NEEDS_NCO
def test_nco_reads_a_zarr_store_through_netcdf_c_4_9_1(work):
    version = _netcdf_c_of_nco()
    if version < (4, 9, 1):
        pytest.skip(
            f"NCO's netCDF-C is {'.'.join(map(str, version))}: Zarr strings came with 4.9.1 (Unidata/netcdf-c#2492)"
        )
    marked = [b for s in NCO_SECTIONS for b in sections()[s] if b.mark == "not run" and b.arg.startswith(ZARR_URL)]
    assert marked
    problems = run_blocks(marked, work, {}, run_marked=(ZARR_URL,))
    assert not problems, "\n".join(problems)


@NEEDS_CDO
def test_the_cdo_commands_of_the_page_run_and_give_xarray_s_numbers(work, nco_run):
    namespace, nco_problems = nco_run
    assert not nco_problems, "the NCO sections, which make the exports, failed:\n" + "\n".join(nco_problems)
    problems = run_blocks([b for s in CDO_SECTIONS for b in sections()[s]], work, namespace)
    assert not problems, "\n".join(problems)


def test_every_block_of_the_page_is_run_by_these_tests_or_says_why_not():
    found = sections()
    assert set(found) == {SETUP, *NCO_SECTIONS, *CDO_SECTIONS}, sorted(found)
    for name, blocks in found.items():
        for b in blocks:
            assert b.lang in ("sh", "python", "yaml"), b.where
            if b.mark == "not run":
                assert b.arg.startswith(ZARR_URL), (b.where, b.arg)  # the one that runs where it can
            if name != CDO_SECTIONS[0]:  # CDO only where its test needs CDO
                assert not re.search(r"^\s*!?\s*cdo\b", b.code, re.M), b.where
    text = (guides.ROOT / "docs" / "index.md").read_text()
    assert re.search(r"^cli_tools$", text, re.M), "docs/index.md lists no cli_tools"
