"""Section 2: the LQR designs beside the thesis's weights and eigenvalues."""

from __future__ import annotations

from typing import Any

import numpy as np

from quadlab.constants import DEFAULT_DT, EIGENVALUE_TOLERANCE
from quadlab.report import (
    Cell,
    Column,
    Details,
    Section,
    Table,
)
from quadlab.report.document import Tone


def _q_text(M) -> str:
    M = np.asarray(M, dtype=float)
    if M.size == 1:
        return f"{M.item():g}"
    if np.count_nonzero(M - np.diag(np.diag(M))) == 0:
        return "diag(" + ", ".join(f"{v:g}" for v in np.diag(M)) + ")"
    return "full " + str(M.tolist())


def design_section(sv) -> Section:
    designs = sv.designs
    overview = []
    n_printed = n_ok = 0
    for a, d in designs.items():
        for sub, s in d["subsystems"].items():
            diff, ok = s["max_abs_difference"], s["reproduced"]
            if ok is not None:
                n_printed += 1
                n_ok += bool(ok)
            if ok is False:
                note = s["errata"] or "not reproduced; no known cause"
                tone: Tone = "warn" if s["errata"] else "bad"
                ok_cell: Cell | str = Cell("no", note, tone)
                diff_cell: Cell | float = Cell(diff, note, tone)
            else:
                ok_cell = {True: "yes", None: "—"}[ok]
                diff_cell = diff
            overview.append(
                [
                    a,
                    sub,
                    f"{s['weights_table'] or 'override'} / {s['eigenvalues_table'] or '—'}",
                    _q_text(s["Q"]),
                    _q_text(s["R"]),
                    ", ".join(f"{k:.3g}" for k in np.asarray(s["K"]).ravel()),
                    diff_cell,
                    ok_cell,
                ]
            )
    blocks: list[Any] = [
        f"Every gain is designed with lqrd at dt = {DEFAULT_DT} s on the integral-augmented "
        "model, integrator state last (docs/errata.md item 6), and its discrete closed-loop "
        "eigenvalues are paired one-to-one with the printed ones. "
        f"{n_ok} of the {n_printed} printed eigenvalue sets reproduce within "
        f"{EIGENVALUE_TOLERANCE:g}; each that does not is highlighted with its cause. "
        "Table 7.26 (fl-static-noint) prints weights but no eigenvalues.",
        Table(
            "design-overview",
            "Weights, gains and agreement with the thesis per subsystem",
            [
                Column("architecture", "Id"),
                Column("subsystem", "Subsystem"),
                Column("tables", "Tables Q,R / λ"),
                Column("q", "Q"),
                Column("r", "R"),
                Column("k", "K̄ (u = −K̄ x̄)"),
                Column("max-diff", "max |λ − λ_thesis|", "-", 6),
                Column("reproduced", "Reproduced"),
            ],
            overview,
        ),
    ]
    eig_tables = []
    for a, d in designs.items():
        rows = []
        for sub, s in d["subsystems"].items():
            thesis = s["thesis_eigenvalues"]
            for i, (re, im) in enumerate(s["eigenvalues"]):
                if thesis is None:
                    rows.append([sub, re, im, None, None, None])
                    continue
                tre, tim = thesis[i]
                diff = abs(complex(re, im) - complex(tre, tim))
                if diff > EIGENVALUE_TOLERANCE:
                    note = s["errata"] or "not reproduced; no known cause"
                    bad: Tone = "warn" if s["errata"] else "bad"
                    rows.append(
                        [
                            sub,
                            Cell(re, note, bad),
                            Cell(im, note, bad),
                            tre,
                            tim,
                            Cell(diff, note, bad),
                        ]
                    )
                else:
                    rows.append([sub, re, im, tre, tim, diff])
        tables = sorted({s["eigenvalues_table"] for s in d["subsystems"].values()} - {None})
        where = ", ".join(f"Table {t}" for t in tables) if tables else "no printed table"
        eig_tables.append(
            Table(
                f"eig-{a}",
                f"{a}: discrete closed-loop eigenvalues, ours beside {where}",
                [
                    Column("subsystem", "Subsystem"),
                    Column("re", "Re λ", "-", 4),
                    Column("im", "Im λ", "-", 4),
                    Column("thesis-re", "Re λ, thesis", "-", 4),
                    Column("thesis-im", "Im λ, thesis", "-", 4),
                    Column("diff", "|λ − λ_thesis|", "-", 6),
                ],
                rows,
            )
        )
    blocks.append(
        Details(
            f"Every eigenvalue, ours beside the thesis's ({len(eig_tables)} tables, one per "
            "architecture)",
            eig_tables,
        )
    )
    return Section("design", "Designs and closed-loop eigenvalues (Tables 7.2–7.26)", blocks)
