"""MkDocs hooks of the documentation site (``mkdocs.yml``: ``hooks``).

* Measured results: one page per directory of ``results/`` (``results/<name>/index.md``) and
  an overview (``results/index.md``), generated at build time from the committed files — the
  run's ``summary.md`` and other Markdown tables, every JSON file rendered as tables, and the
  images — so no figure of a results page is copied by hand. :func:`result_pages` is the
  generator; the pages go into the nav after ``results/index.md``. ``reference/columns.md``
  (:func:`columns_page`) lists the trial and summary columns from the code.
* Optional pages (:data:`OPTIONAL_PAGES`): a nav entry naming one of them is left out, with an
  INFO line, when the file is not in ``docs/``; every other missing nav file stays an error.
* Docstrings: the Sphinx roles of the code's docstrings (``:func:`x```, ``:class:`~a.B```)
  become plain code in the API reference.
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path
from typing import Any

log = logging.getLogger("mkdocs.hooks.ik_testbed")

OPTIONAL_PAGES = ("continuity.md", "runs.md", "ros.md", "performance.md")
"""Pages written beside this site's own; listed in the nav only when present."""
RESULTS_INDEX = "results/index.md"
IMAGE_SUFFIXES = (".png", ".gif", ".jpg", ".jpeg")
MAX_JSON_ROWS = 60
"""Rows of a key/value table of a JSON file beyond which the rest is summarised in a line."""

REGENERATE = {
    "bench": "ik-testbed bench",
    "bench_overhead_iiwa14": "ik-testbed bench --overhead --robot iiwa14 "
                             "--out results/bench_overhead_iiwa14",
    "bench_scaling": "ik-testbed bench --scaling --workers 2 --sweep "
                     "experiments/scale_sweep.toml",
    "bench_tracking": "ik-testbed bench --tracking",
    "feasible_psi": "ik-testbed feasible-psi --robot nero",
    "fuzz": "IK_FUZZ_SCALE=50 IK_FUZZ_REPORT=results/fuzz/counts.json "
            "python -m pytest tests/test_fuzz.py",
    "hu2020": "ik-testbed reproduce hu2020",
    "scale": "ik-testbed bench --grid --workers 2",
    "simulate": "ik-testbed simulate --self-motion --robot nero; "
                "ik-testbed simulate results/hu2020 --variant arm_angle --task arc",
    "viewer": "python -m testbed.viewer.browser --out results/viewer",
}
"""The command that regenerates a results directory that is not an experiment config's run
(those are ``ik-testbed run experiments/<name>.toml --out results/<name>`` and
``ik-testbed report results/<name>``)."""


# ------------------------------------------------------------------ generated results pages
WHAT = {
    "bench_overhead_iiwa14": "each peer's wrapper against its bare library call, on iiwa14",
    "bench_scaling": "serial against Dask workers: the machine's ceiling, 10⁶ arm_angle "
                     "solves, a config of every solver; wall time and peak memory",
    "bench_tracking": "trajectory tracking: arm_angle's continuity modes beside DLS and mink",
    "feasible_psi": "the joints of NERO against ψ with the feasible set shaded",
    "fuzz": "hostile targets and seeds against every solver: refusals, claims, verifications",
    "simulate": "renders of a null-space sweep and of a replayed trajectory",
    "viewer": "the browser viewer: a screenshot and the latency of a target move",
}
"""What a results directory without a run's metadata holds (the overview's "what")."""


def _what(name: str, meta: dict[str, Any], limit: int = 110) -> str:
    """One line for the overview: the run's description, cut at a word near ``limit``."""
    text = " ".join(str(meta.get("description", "")).split()) or WHAT.get(name, "–")
    if len(text) > limit:
        text = text[:limit].rsplit(" ", 1)[0].rstrip(",;:") + " …"
    return text.replace("|", "\\|")


def _number(value: Any) -> str:
    """A JSON leaf for a table cell: floats to 4 significant figures."""
    if isinstance(value, bool) or value is None:
        return str(value).lower() if isinstance(value, bool) else "–"
    if isinstance(value, float):
        if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e6):
            return f"{value:.3e}"
        return f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join(_number(v) for v in value) if len(value) <= 8 else \
            f"{len(value)} values"
    return str(value).replace("|", "\\|").replace("\n", " ")


def _is_leaf(value: Any) -> bool:
    return not isinstance(value, dict)


def _json_sections(data: Any, path: str) -> list[str]:
    """Markdown of a JSON value: its scalar members as a key/value table, a member that maps
    names to objects of scalars as one table (a row per name), deeper members recursively
    under a heading naming their key path."""
    if _is_leaf(data):
        return [f"`{path}`: {_number(data)}", ""]
    lines: list[str] = []
    leaves = {k: v for k, v in data.items() if _is_leaf(v)}
    if leaves:
        lines += ["| key | value |", "|---|---|"]
        items = list(leaves.items())
        lines += [f"| {k} | {_number(v)} |" for k, v in items[:MAX_JSON_ROWS]]
        if len(items) > MAX_JSON_ROWS:
            lines.append(f"| … | {len(items) - MAX_JSON_ROWS} more keys in the file |")
        lines.append("")
    for key, value in data.items():
        if _is_leaf(value):
            continue
        name = f"{path}.{key}" if path else key
        rows = list(value.values())
        if rows and all(isinstance(r, dict) and all(map(_is_leaf, r.values())) for r in rows):
            columns = list(dict.fromkeys(c for r in rows for c in r))
            lines += [f"**{name}**", "", "| | " + " | ".join(columns) + " |",
                      "|---|" + "---|" * len(columns)]
            lines += ["| " + str(k) + " | " + " | ".join(_number(r.get(c)) for c in columns)
                      + " |" for k, r in value.items()]
            lines.append("")
        else:
            lines += [f"**{name}**", "", *_json_sections(value, name)]
    return lines


def _demoted(markdown: str) -> str:
    """Markdown with every ATX heading one level deeper (outside code fences)."""
    out, fenced = [], False
    for line in markdown.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        out.append("#" + line if not fenced and re.match(r"#{1,5} ", line) else line)
    return "\n".join(out)


def _regenerate(name: str, root: Path) -> str:
    if name in REGENERATE:
        return REGENERATE[name]
    if (root / "experiments" / f"{name}.toml").exists():
        return (f"ik-testbed run experiments/{name}.toml --out results/{name} --force && "
                f"ik-testbed report results/{name}")
    return "see the directory's files"


def _metadata(directory: Path) -> dict[str, Any]:
    for candidate in ("metadata.json", *sorted(p.name for p in directory.glob("*.json"))):
        path = directory / candidate
        if path.exists():
            try:
                data = json.loads(path.read_text())
            except ValueError:
                continue
            meta = data.get("metadata", data) if isinstance(data, dict) else {}
            if isinstance(meta, dict) and ("date_utc" in meta or "experiment" in meta):
                return meta
    return {}


def result_page(directory: Path, root: Path) -> tuple[str, list[Path]]:
    """The Markdown page of one results directory and its image files (every one, to be
    copied beside it, so other pages can show them too). ``root``: the repository (for the
    regeneration command)."""
    name = directory.name
    summary = directory / "summary.md"
    lines = [f"# {name}", "",
             f"Generated from the committed files of `results/{name}/` when the site is "
             f"built. Regenerate them with `{_regenerate(name, root)}`.", ""]
    shown: set[str] = set()
    if summary.exists():
        text = summary.read_text()
        body = text.split("\n", 1)[1] if text.startswith("# ") else text
        lines += [body.strip(), ""]
        shown |= set(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text))
    for extra in sorted(directory.glob("*.md")):
        if extra.name == "summary.md":
            continue
        text = extra.read_text()
        lines += [_demoted(text).strip(), ""]
        shown |= set(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text))
    for sub in sorted(p for p in directory.iterdir() if p.is_dir()):
        for extra in sorted(sub.glob("*.md")):  # one level down: a run per sub-directory
            text = extra.read_text()
            body = text.split("\n", 1)[1] if text.startswith("# ") else text
            lines += [f"## {sub.name}", "", _demoted(body).strip(), ""]
    for data_file in sorted(directory.glob("*.json")):
        if data_file.name == "metadata.json" and summary.exists():
            continue  # the summary's header holds it
        try:
            data = json.loads(data_file.read_text())
        except ValueError as exc:
            lines += [f"## {data_file.name}", "", f"Not readable as JSON ({exc}).", ""]
            continue
        lines += [f"## {data_file.name}", "", *_json_sections(data, "")]
    unshown = [p for p in sorted(directory.iterdir())
               if p.suffix.lower() in IMAGE_SUFFIXES and p.name not in shown]
    if unshown and not summary.exists():
        lines += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in unshown] + [""]
    # every image is copied, shown or not, so that other pages can show any committed figure
    images = [p for p in sorted(directory.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES]
    return "\n".join(lines), images


def result_pages(results_dir: Path) -> dict[str, tuple[str, list[Path]]]:
    """``{page path in docs: (Markdown, images)}`` for every directory of ``results_dir`` and
    the overview ``results/index.md``."""
    root = results_dir.parent
    pages: dict[str, tuple[str, list[Path]]] = {}
    rows = ["| results | what | date (UTC) | commit | status |", "|---|---|---|---|---|"]
    for directory in sorted(p for p in results_dir.iterdir() if p.is_dir()):
        if not any(p.is_file() for p in directory.rglob("*")):
            continue
        pages[f"results/{directory.name}/index.md"] = result_page(directory, root)
        meta = _metadata(directory)
        rows.append(f"| [{directory.name}]({directory.name}/index.md) | "
                    f"{_what(directory.name, meta)} | "
                    f"{str(meta.get('date_utc', '–'))[:16]} | "
                    f"{str(meta.get('git_commit', '–'))[:10]} | {meta.get('status', '–')} |")
    overview = ["# Measured results", "",
                "Every page of this section is generated, when the site is built, from the "
                "files committed under `results/`: each run's `summary.md` (written by "
                "`ik-testbed report`), its other tables, its JSON files rendered as tables, "
                "and its figures. Each page names the command that regenerates its directory.",
                "", "Timings were measured on a shared 2-core virtual machine: compare the "
                "ratios within one run rather than absolute times across runs.", "", *rows, ""]
    pages[RESULTS_INDEX] = ("\n".join(overview), [])
    return pages


# ------------------------------------------------------------------ generated reference
COLUMNS_PAGE = "reference/columns.md"


def columns_page() -> str:
    """The columns of the trial table (:data:`testbed.results.COLUMNS`: Arrow type, unit,
    meaning) and of the report's summary (:data:`testbed.report.SUMMARY_GLOSSARY`), from the
    code that defines them."""
    from testbed.report import SUMMARY_GLOSSARY
    from testbed.results import COLUMNS

    lines = ["# Columns", "",
             "Generated from `testbed.results.COLUMNS` and `testbed.report.SUMMARY_GLOSSARY` "
             "when the site is built.", "",
             "## The trial table (`trials.parquet`, `Results.frame`)", "",
             "One row per solve. Columns a task kind does not use hold nulls.", "",
             "| column | Arrow type | unit | meaning |", "|---|---|---|---|"]
    lines += [f"| `{c.name}` | `{c.type}` | {c.unit or '–'} | {c.doc} |" for c in COLUMNS]
    lines += ["", "## The summary (`summary.csv`, `Results.summary()`, `Report.summary`)", "",
              "One row per (robot, variant, task, timing mode); each task kind fills its own "
              "columns.", "", "| column | unit | meaning |", "|---|---|---|"]
    lines += [f"| `{name}` | {unit or '–'} | {doc} |"
              for name, (unit, doc) in SUMMARY_GLOSSARY.items()]
    return "\n".join([*lines, ""])


# ------------------------------------------------------------------ nav
def _prune(nav: list, docs_dir: Path) -> list:
    """``nav`` without the entries of optional pages missing from ``docs_dir``."""
    out = []
    for item in nav:
        if isinstance(item, dict):
            (title, target), = item.items()
            if isinstance(target, list):
                out.append({title: _prune(target, docs_dir)})
                continue
        else:
            target = item
        if target in OPTIONAL_PAGES and not (docs_dir / target).exists():
            log.info("optional page %s is not in docs/: left out of the nav", target)
            continue
        out.append(item)
    return out


def _insert_results(nav: list, entries: list) -> bool:
    """Insert ``entries`` after the ``results/index.md`` entry of ``nav`` (in place)."""
    for i, item in enumerate(nav):
        target = next(iter(item.values())) if isinstance(item, dict) else item
        if target == RESULTS_INDEX:
            nav[i + 1:i + 1] = entries
            return True
        if isinstance(target, list) and _insert_results(target, entries):
            return True
    return False


_PAGES: dict[str, tuple[str, list[Path]]] = {}


def on_config(config):
    """Prune missing optional pages from the nav; generate the results pages and list them."""
    root = Path(config.config_file_path).parent
    _PAGES.clear()
    _PAGES.update(result_pages(root / "results"))
    if config.nav:
        config.nav = _prune(config.nav, Path(config.docs_dir))
        entries = [{path.split("/")[1]: path} for path in _PAGES if path != RESULTS_INDEX]
        if not _insert_results(config.nav, entries):
            log.warning("the nav has no %s entry: the results pages are not listed",
                        RESULTS_INDEX)
    return config


def on_files(files, config):
    """Add the generated results pages and their images to the site's files."""
    from mkdocs.structure.files import File

    files.append(File.generated(config, COLUMNS_PAGE, content=columns_page()))
    for path, (markdown, images) in _PAGES.items():
        files.append(File.generated(config, path, content=markdown))
        folder = path.rsplit("/", 1)[0]
        for image in images:
            files.append(File.generated(config, f"{folder}/{image.name}",
                                        abs_src_path=str(image)))
    return files


_ROLE = re.compile(r":(?:py:)?(?:func|class|mod|meth|data|attr|exc|obj|const|term):"
                   r"<code>(?:~(?:[\w.]+\.)?)?")


def sphinx_roles_to_code(html: str) -> str:
    """``:func:<code>a.b</code>`` → ``<code>a.b</code>``; ``:class:<code>~a.B</code>`` →
    ``<code>B</code>`` (Sphinx's tilde: the last component only)."""
    return _ROLE.sub("<code>", html)


_ROLE_TEXT = re.compile(r":(?:py:)?(?:func|class|mod|meth|data|attr|exc|obj|const|term):"
                        r"(?:~(?:[\w.]+\.)?)?")


def _plain_titles(links) -> None:
    """Sphinx roles out of table-of-contents titles (a docstring's section headings)."""
    for link in links:
        link.title = _ROLE_TEXT.sub("", link.title)
        _plain_titles(link.children)


def on_page_content(html, page, config, files):
    """Sphinx roles in rendered docstrings (and their headings) become plain code."""
    _plain_titles(page.toc)
    return sphinx_roles_to_code(html)
