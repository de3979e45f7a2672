r"""LaTeX tables of run summaries, ready to ``\input`` into a paper.

:func:`latex_table` writes one ``table`` float::

    \begin{table}[t]
    \centering
    \small
    \setlength{\tabcolsep}{4pt}
    \caption{...}
    \label{...}
    \begin{tabular}{llrr}
    \toprule
    robot & variant & \shortstack[r]{verified \\ (\%)} & \shortstack[r]{median \\ ($\mu$s)} \\
    \midrule
    nero & pinocchio\_dls[restarts=0] & 67.3 & 859 \\
    \bottomrule
    \end{tabular}
    \end{table}

Required packages: ``booktabs`` (``\toprule``, ``\midrule``, ``\bottomrule``) only; everything
else is the LaTeX kernel (``\shortstack`` for two-line headers, ``$\mu$s`` for microseconds, so
no text-companion fonts are needed; no ``siunitx``). Checked with pdflatex and lualatex of
Debian's TeX Live 2022 (``tests/test_latex.py`` compiles it where an engine is installed).

Conventions: identifiers (robot, variant, task names) are escaped (``_ % & # $ { } ~ ^ \``
and ``< > |``; a cell starting with ``[`` is braced so ``\\`` cannot take it as its optional
argument; Greek letters become math, other non-ASCII characters their ASCII base letter).
Numbers: integers (and float columns holding only whole numbers, e.g. counts with a missing
row) as integers; other values to 3 significant figures (1055.4 → 1060, 0.07213 → 0.0721),
without exponent between 1e-3 and 1e6, beyond that as ``$m \times 10^{e}$``; percentages
(columns ending ``_pct``) with one decimal, more where that would round a value to 0 or 100
it is not (99.98 stays 99.98); NaN and None as ``--``. Numeric columns are
right-aligned, text columns left-aligned. Headers are LaTeX (not escaped) with their unit.
"""

from __future__ import annotations

import math
import numbers
import re
import unicodedata
from collections.abc import Callable, Mapping

import numpy as np
import pandas as pd

_MU = r"$\mu$s"
HEADERS: dict[str, str] = {
    "robot": "robot", "variant": "variant", "task": "task", "kind": "kind", "n": "$n$",
    "timing_mode": "timing",
    "verified_pct": "verified\n(\\%)", "claimed_pct": "claimed\n(\\%)",
    "false_successes": "false\nsucc.", "errors": "errors", "failures": "failures",
    "median_us": f"median\n({_MU})", "p95_us": f"p95\n({_MU})", "p99_us": f"p99\n({_MU})",
    "sgm_us": f"SGM\n({_MU})", "ratio_vs_baseline": "ratio to\nbaseline",
    "margin_median": "median\nmargin (rad)", "margin_min": "min\nmargin (rad)",
    "jump_max": "largest\nstep (rad)", "jump_median": "median\nstep (rad)",
    "reference_jump_max": "generating\nstep (rad)", "jump_ratio": "step\nratio",
    "jumps_over": "steps $>$\nthreshold", "jumps_reported": "jumps\nreported",
    "elbow_step_max_mm": "max elbow\nstep (mm)", "psi_step_max": "max $|\\Delta\\psi|$\n(rad)",
    "feasible_pct": "feasible\n$\\psi$ (\\%)", "drift_max_m": "max\ndrift (m)",
    "drift_rot_max_rad": "max rot.\ndrift (rad)", "max_step_rad": "max\nstep (rad)",
    "sweep_us": f"sweep\n({_MU})",
}
"""Default header (LaTeX, with unit; a newline breaks it) of every summary column of
:mod:`testbed.report`."""

RANDOM_TABLE = ["robot", "variant", "verified_pct", "false_successes", "median_us", "p95_us",
                "ratio_vs_baseline", "margin_median"]
TRAJECTORY_TABLE = ["robot", "variant", "task", "verified_pct", "failures", "jump_max",
                    "reference_jump_max", "jump_ratio", "jumps_reported", "median_us"]
SELF_MOTION_TABLE = ["robot", "variant", "feasible_pct", "drift_max_m"]
GENERIC_TABLE = ["robot", "variant", "task", "verified_pct", "false_successes", "median_us"]

_SPECIAL = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
    "<": r"\textless{}", ">": r"\textgreater{}", "|": r"\textbar{}",
}
_UNICODE = {
    "µ": r"$\mu$", "μ": r"$\mu$", "×": r"$\times$", "±": r"$\pm$", "°": r"$^\circ$",
    "≤": r"$\leq$", "≥": r"$\geq$", "–": "--", "—": "---", "−": "$-$", "·": r"$\cdot$",
    "∞": r"$\infty$", "→": r"$\to$", "’": "'", "‘": "`", "“": "``", "”": "''",
}


def escape_latex(text: object) -> str:
    """``text`` as LaTeX text: special characters escaped, non-ASCII made safe for pdflatex."""
    out = []
    for ch in str(text):
        if ch in _SPECIAL:
            out.append(_SPECIAL[ch])
        elif ord(ch) < 128:
            out.append(ch)
        elif ch in _UNICODE:
            out.append(_UNICODE[ch])
        else:
            name = unicodedata.name(ch, "")
            match = re.fullmatch(r"GREEK (SMALL|CAPITAL) LETTER (\w+)", name)
            if match:
                letter = match.group(2).lower()
                letter = {"lamda": "lambda"}.get(letter, letter)
                if match.group(1) == "CAPITAL":
                    letter = letter.capitalize()
                out.append(f"$\\{letter}$")
                continue
            ascii_ = unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode()
            out.append("".join(_SPECIAL.get(c, c) for c in ascii_) or "?")
    cell = "".join(out)
    return "{[}" + cell[1:] if cell.startswith("[") else cell


def _is_missing(value: object) -> bool:
    if value is None or value is pd.NA or value is pd.NaT:
        return True
    return isinstance(value, (float, np.floating)) and math.isnan(value)


def _sci(value: float) -> str:
    mantissa, exponent = f"{value:.2e}".split("e")
    return f"${mantissa} \\times 10^{{{int(exponent)}}}$"


def format_number(value: object, sig: int = 3) -> str:
    """A number as a table cell: integers exact, floats to ``sig`` significant figures (below
    1e-3 or from 1e6 on: ``$m \\times 10^{e}$``), NaN/None as ``--``, ±∞ as ``$\\infty$``."""
    if _is_missing(value):
        return "--"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    v = float(value)
    if math.isinf(v):
        return "$\\infty$" if v > 0 else "$-\\infty$"
    if v == 0:
        return "0"
    v = float(f"{v:.{sig - 1}e}")  # rounded to sig significant figures first
    if abs(v) < 1e-3 or abs(v) >= 1e6:
        return _sci(v)
    if abs(v) >= 10 ** (sig - 1):
        return f"{v:.0f}"
    return f"{v:.{sig - 1 - math.floor(math.log10(abs(v)))}f}"


def format_percent(value: object) -> str:
    """A percentage (0-100): an integer if it is one, else one decimal, more decimals (up to 4)
    where one would show 0 or 100 for a value that is not."""
    if _is_missing(value):
        return "--"
    v = float(value)  # type: ignore[arg-type]
    if abs(v - round(v)) < 1e-9:
        return str(round(v))
    for decimals in range(1, 5):
        text = f"{v:.{decimals}f}"
        if float(text) not in (0.0, 100.0):
            return text
    return "$<$0.0001" if v < 50 else "$>$99.9999"


def _is_numeric(series: pd.Series) -> bool:
    return pd.api.types.is_numeric_dtype(series) and not pd.api.types.is_bool_dtype(series)


def _is_integral(series: pd.Series) -> bool:
    """A numeric column whose every finite value is an integer (counts stored as floats
    because a row lacks them)."""
    values = series.to_numpy(dtype=float)
    finite = values[np.isfinite(values)]
    return bool(len(finite)) and bool(np.all(finite == np.round(finite)))


def _header(text: str, align: str) -> str:
    r"""A header cell; a newline in ``text`` breaks it into lines (``\shortstack``, the bottom
    line on the row's baseline)."""
    if "\n" not in text:
        return text
    return f"\\shortstack[{align}]{{" + r" \\ ".join(text.split("\n")) + "}"


def _integer_cell(value: object) -> str:
    return "--" if _is_missing(value) else (
        format_number(value) if math.isinf(float(value)) else str(round(float(value))))


def latex_table(summary: pd.DataFrame, columns: list[str], caption: str, label: str,
                headers: dict[str, str] | None = None, *,
                formats: Mapping[str, Callable[[object], str]] | None = None,
                size: str | None = None, tabcolsep: str = "4pt") -> str:
    r"""One booktabs ``table`` (placement ``[t]``) of ``summary``'s ``columns`` in that order.

    Columns absent from ``summary`` are left out. ``caption`` is LaTeX, used as given (escape
    identifiers in it with :func:`escape_latex`); ``label`` is reduced to letters, digits and
    ``:-.``. ``headers`` maps a column to its LaTeX header (default :data:`HEADERS`, else
    the escaped column name); ``formats`` a column to a cell formatter (default: percentages
    for ``*_pct`` columns, :func:`format_number` for numbers, :func:`escape_latex` for text).
    ``size`` is a font-size command placed inside the float (default ``\small``, and
    ``\footnotesize`` for more than 8 columns; ``""`` for none); ``tabcolsep`` the half
    column gap (LaTeX's default is 6pt; ``""`` keeps it)."""
    present = [c for c in columns if c in summary.columns]
    if not present:
        from testbed.errors import RunDataError

        raise RunDataError(f"none of the columns {columns} is in the summary")
    heads = {**HEADERS, **(headers or {})}
    formats = dict(formats or {})
    numeric = {c: _is_numeric(summary[c]) for c in present}
    cells: dict[str, Callable[[object], str]] = {}
    for c in present:
        if c in formats:
            cells[c] = formats[c]
        elif numeric[c] and c.endswith("_pct"):
            cells[c] = format_percent
        elif numeric[c] and _is_integral(summary[c]):
            cells[c] = _integer_cell
        elif numeric[c]:
            cells[c] = format_number
        else:
            cells[c] = lambda v: "--" if _is_missing(v) else escape_latex(v)
    spec = "".join("r" if numeric[c] else "l" for c in present)
    safe_label = re.sub(r"[^A-Za-z0-9:.-]+", "-", label).strip("-") or "tab:summary"
    lines = [r"\begin{table}[t]", r"\centering"]
    size = (r"\small" if len(present) <= 8 else r"\footnotesize") if size is None else size
    if size:
        lines.append(size)
    if tabcolsep:
        lines.append(f"\\setlength{{\\tabcolsep}}{{{tabcolsep}}}")
    lines += [f"\\caption{{{caption}}}", f"\\label{{{safe_label}}}",
              f"\\begin{{tabular}}{{{spec}}}", r"\toprule",
              " & ".join(_header(heads.get(c, escape_latex(c)), "r" if numeric[c] else "l")
                         for c in present) + r" \\",
              r"\midrule"]
    for _, row in summary[present].iterrows():
        lines.append(" & ".join(cells[c](row[c]) for c in present) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def _label_part(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.-]+", "-", str(text)).strip("-").lower()


def latex_summary(summary: pd.DataFrame, experiment: str = "") -> str:
    r"""``summary.tex``: one :func:`latex_table` per task kind present in ``summary`` (column
    ``kind``), with the columns :data:`RANDOM_TABLE`, :data:`TRAJECTORY_TABLE` and
    :data:`SELF_MOTION_TABLE` (those present; another kind, from a task plugin,
    :data:`GENERIC_TABLE`), with a ``timing`` column after the variant where the summary holds
    several timing modes. Labels ``tab:<experiment>-<kind>``. Needs ``\usepackage{booktabs}``."""
    name = escape_latex(experiment) if experiment else "run"
    parts = {
        "random_poses": (RANDOM_TABLE, (
            f"{name}: random reachable poses. Verified: the harness's check of the returned "
            "joints (forward kinematics and joint limits); false succ.: solves claimed "
            "solved that fail it; times per solve; ratio to baseline: shifted geometric mean "
            "of the time (failures charged the time budget) over the baseline's; median "
            "joint-limit margin of the verified solutions.")),
        "trajectory": (TRAJECTORY_TABLE, (
            f"{name}: trajectories. Failures: steps not verified; largest step: largest "
            "joint step along the path (L$\\infty$); generating step: the same for the joint "
            "path the targets were made from; step ratio: their quotient; jumps reported: "
            "steps the solver declared discontinuous; median time per step.")),
        "self_motion": (SELF_MOTION_TABLE, (
            f"{name}: self-motion sweeps over the arm angle $\\psi$. Feasible: fraction of "
            "the swept $\\psi$ with an in-limits solution; max drift: largest end-effector "
            "position error along the sweep.")),
    }
    tables = []
    kinds = summary["kind"] if "kind" in summary else pd.Series(["random_poses"] *
                                                                 len(summary))
    for kind in dict.fromkeys(kinds):  # a kind of a task plugin: a generic table
        if kind not in parts:
            parts[kind] = (GENERIC_TABLE, f"{name}: {escape_latex(kind)} tasks.")
    for kind, (columns, caption) in parts.items():
        part = summary[kinds.to_numpy() == kind]
        if part.empty:
            continue
        if "note" in part:  # refused / not supported: no numbers to show
            part = part[part["note"].isna()]
        if part.empty or not any(c in part.columns for c in columns):
            continue
        if "timing_mode" in part and part["timing_mode"].nunique() > 1:  # keep modes apart
            columns = [*columns[:2], "timing_mode", *columns[2:]]
        label = f"tab:{_label_part(experiment) or 'run'}-{_label_part(kind)}"
        tables.append(latex_table(part, columns, caption, label))
    header = (f"% {escape_latex(experiment) if experiment else 'run'}: generated by "
              "ik-testbed report; needs \\usepackage{booktabs}\n")
    return header + "\n".join(tables)
