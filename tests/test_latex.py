"""LaTeX tables (testbed.latex) and the summary.tex that write_report writes: structure always
(balanced environments, booktabs rules, escaped identifiers, cells = columns), and a real
compile with pdflatex / lualatex / xelatex where one is on PATH.

Debian: ``apt-get install -y --no-install-recommends texlive-latex-base
texlive-latex-recommended`` gives pdflatex and booktabs."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from testbed.latex import (
    HEADERS,
    escape_latex,
    format_number,
    format_percent,
    latex_summary,
    latex_table,
)
from testbed.report import write_report
from tests.synthetic_trials import write_synthetic_run

HOSTILE = ["a_b", "50%", "R&D", "#1", "$x", "{y}", "~z", "^w", "back\\slash", "[bracket]",
           "ψ-sweep", "µs", "<a>|b"]


def _strip_math(line: str) -> str:
    """``line`` without its ``$...$`` spans (an escaped ``\\$`` is text)."""
    return re.sub(r"(?<!\\)\$.*?(?<!\\)\$", "", line)


def _split_cells(row: str) -> list[str]:
    """Top-level cells of a tabular row (an escaped ``\\&`` is text)."""
    return re.split(r"(?<!\\)&", row)


def check_structure(tex: str) -> int:
    """Assert the structural rules of a summary.tex; returns the number of tables."""
    stack = []
    for kind, env in re.findall(r"\\(begin|end)\{([a-z*]+)\}", tex):
        if kind == "begin":
            stack.append(env)
        else:
            assert stack and stack.pop() == env, f"unbalanced \\end{{{env}}}"
    assert not stack, f"unclosed environments {stack}"
    tables = tex.count(r"\begin{table}")
    assert tables == tex.count(r"\begin{tabular}") >= 1
    for rule in ("toprule", "midrule", "bottomrule"):
        assert tex.count(f"\\{rule}") == tables, rule
    for field in ("caption", "label"):
        assert tex.count(f"\\{field}{{") == tables, field
    labels = re.findall(r"\\label\{([^}]*)\}", tex)
    assert len(set(labels)) == len(labels) and all(re.fullmatch(r"[A-Za-z0-9:.-]+", x)
                                                   for x in labels)
    for line in tex.splitlines():
        if line.startswith("%"):
            continue
        text = _strip_math(line)
        assert not re.search(r"(?<!\\)[_#^~]", text.replace(r"\textasciitilde{}", "")
                             .replace(r"\textasciicircum{}", "")), line
        assert not re.search(r"(?<!\\)%", text), line  # an unescaped % would comment out
    for spec, body in re.findall(r"\\begin\{tabular\}\{([lrc]+)\}(.*?)\\end\{tabular\}", tex,
                                 flags=re.S):
        rows = [ln for ln in body.strip().splitlines()
                if ln and not re.fullmatch(r"\\(top|mid|bottom)rule", ln)]
        assert rows
        for row in rows:
            assert row.endswith(r" \\"), row
            assert len(_split_cells(row)) == len(spec), (spec, row)
    return tables


def _summary() -> pd.DataFrame:
    rows = []
    for k, name in enumerate(HOSTILE):
        rows.append({"robot": "nero", "variant": name, "task": "random_poses",
                     "kind": "random_poses", "n": 100, "verified_pct": [100.0, 99.98, 67.3][k % 3],
                     "false_successes": k, "median_us": 3.14159 * 10 ** (k % 5),
                     "p95_us": np.nan, "ratio_vs_baseline": 0.0123, "margin_median": 0.5,
                     "extra_column": "not in the table"})
    rows.append({"robot": "iiwa14", "variant": "mink", "task": "line", "kind": "trajectory",
                 "n": 30, "verified_pct": 90.0, "failures": 3.0, "jump_max": 2.5,
                 "reference_jump_max": np.nan, "jump_ratio": np.nan, "jumps_reported": 0.0,
                 "median_us": 250.0})
    rows.append({"robot": "iiwa14", "variant": "arm_angle", "task": "self_motion",
                 "kind": "self_motion", "feasible_pct": 46.7, "drift_max_m": 6.1e-16})
    rows.append({"robot": "iiwa14", "variant": "pinocchio_dls", "task": "self_motion",
                 "kind": "self_motion", "note": "not_supported: solver has no self_motion"})
    return pd.DataFrame(rows)


def test_numbers_have_three_significant_figures_integers_and_dashes():
    cases = {0.07213: "0.0721", 4.144: "4.14", 67.34: "67.3", 99.99: "100", 1055.4: "1060",
             27561.0: "27600", 0.9996: "1.00", 9.996: "10.0", 0.0: "0", 7: "7", np.int64(12): "12",
             np.nan: "--", None: "--", np.inf: r"$\infty$"}
    for value, text in cases.items():
        assert format_number(value) == text, value
    assert format_number(3.2e-5) == r"$3.20 \times 10^{-5}$"
    assert format_number(2.5e7) == r"$2.50 \times 10^{7}$"
    assert [format_percent(v) for v in (100.0, 99.98, 67.34, 0.004, 55.000000000001, np.nan)] \
        == ["100", "99.98", "67.3", "0.004", "55", "--"]


def test_identifiers_are_escaped():
    assert escape_latex("pinocchio_dls[restarts=50]") == r"pinocchio\_dls[restarts=50]"
    assert escape_latex("[x]_1") == r"{[}x]\_1"  # not an optional argument of \\
    assert escape_latex("50% & #1 $ {a} ~ ^ \\") == \
        r"50\% \& \#1 \$ \{a\} \textasciitilde{} \textasciicircum{} \textbackslash{}"
    assert escape_latex("ψ µ é") == r"$\psi$ $\mu$ e"
    assert escape_latex("a<b>|c") == r"a\textless{}b\textgreater{}\textbar{}c"


def test_table_layout_columns_alignment_and_absent_columns():
    summary = _summary()
    part = summary[summary["kind"] == "random_poses"]
    tex = latex_table(part, ["robot", "variant", "verified_pct", "median_us", "not_a_column",
                             "p95_us"], "A caption with $\\psi$.", "tab:my_table x",
                      headers={"robot": "Robot"})
    assert check_structure(tex) == 1
    assert tex.startswith("\\begin{table}[t]\n\\centering\n")
    assert "\\begin{tabular}{llrrr}" in tex  # text left, numbers right, absent column left out
    assert "\\label{tab:my-table-x}" in tex and "\\caption{A caption with $\\psi$.}" in tex
    header = tex.split("\\toprule\n")[1].splitlines()[0]
    assert header.startswith("Robot & variant & ") and "$\\mu$s" in header
    assert "not a" not in tex and "extra" not in tex
    first = tex.split("\\midrule\n")[1].splitlines()[0]
    assert first == r"nero & a\_b & 100 & 3.14 & -- \\"
    with pytest.raises(ValueError, match="none of the columns"):
        latex_table(part, ["nothing"], "c", "l")


def test_summary_has_one_table_per_task_kind_with_its_columns():
    tex = latex_summary(_summary(), "my_experiment")
    assert check_structure(tex) == 3
    labels = re.findall(r"\\label\{([^}]*)\}", tex)
    assert labels == ["tab:my-experiment-random-poses", "tab:my-experiment-trajectory",
                      "tab:my-experiment-self-motion"]
    tables = tex.split("\\begin{table}")[1:]
    assert "\\begin{tabular}{llrrrrrr}" in tables[0]  # robot variant + 6 numbers
    assert "\\begin{tabular}{lllrrrrrrr}" in tables[1]
    assert "\\begin{tabular}{llrr}" in tables[2]
    assert "not\\_supported" not in tex and "pinocchio\\_dls" not in tables[2]
    assert r"iiwa14 & mink & line & 90 & 3 & 2.50 & -- & -- & 0 & 250 \\" in tables[1]
    for column in ("verified_pct", "median_us", "jump_max", "feasible_pct"):
        assert "(" in HEADERS[column] or "ratio" in HEADERS[column]  # a unit in every header


@pytest.fixture(scope="module")
def summary_tex(tmp_path_factory):
    """summary.tex as write_report writes it for a synthetic run."""
    run = write_synthetic_run(tmp_path_factory.mktemp("run"))
    write_report(run)
    return run / "summary.tex"


def test_write_report_writes_the_booktabs_summary(summary_tex):
    tex = summary_tex.read_text()
    assert check_structure(tex) == 3
    assert "dls[restarts=0]" in tex and "eaik" not in tex.split("\\midrule")[1].split(
        "\\bottomrule")[0]  # the refused variant has no row of numbers
    assert (summary_tex.parent / "summary.csv").is_file()


ENGINES = ("pdflatex", "lualatex", "xelatex")


def _engine() -> str | None:
    return next((e for e in ENGINES if shutil.which(e)), None)


@pytest.mark.skipif(_engine() is None, reason="no LaTeX engine (pdflatex, lualatex or "
                    "xelatex) on PATH: apt-get install -y --no-install-recommends "
                    "texlive-latex-base texlive-latex-recommended")
def test_summary_tex_compiles(summary_tex, tmp_path):
    (tmp_path / "summary.tex").write_text(summary_tex.read_text())
    (tmp_path / "hostile.tex").write_text(latex_summary(_summary(), "a_b%c"))
    (tmp_path / "doc.tex").write_text(
        "\\documentclass{article}\n\\usepackage{booktabs}\n\\begin{document}\n"
        "\\input{summary.tex}\n\\input{hostile.tex}\n\\end{document}\n")
    engine = _engine()
    done = subprocess.run([engine, "-interaction=nonstopmode", "-halt-on-error",
                           "-no-shell-escape", "doc.tex"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300, stdin=subprocess.DEVNULL)
    log = (tmp_path / "doc.log").read_text(errors="replace")
    assert done.returncode == 0, log[-3000:]
    assert (tmp_path / "doc.pdf").stat().st_size > 1000
    assert "Missing character" not in log and "Undefined control sequence" not in log
    assert len(re.findall(r"\\begin\{table\}", summary_tex.read_text())) == 3
