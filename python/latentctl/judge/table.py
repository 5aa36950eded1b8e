"""Table I: stabilisation results under the strict protocol and the paper's looser reading, beside the
paper's numbers, with 95 % Wilson intervals."""

from __future__ import annotations

from typing import Any


from latentctl.judge.physics import MARGINS

PAPER = {"latent": {"success": 0.946, "feasible": 1.0, "success_and_feasible": 0.946},
         "input": {"success": 0.626, "feasible": 0.593, "success_and_feasible": 0.259}}


def describe(result: dict[str, Any]) -> str:
    """A row label that tells settings apart: method, head, decoding, contacts, loss and step size."""
    c = result["config"]
    if result["method"] == "input":
        return f"input-AM ({'contact-consistent' if c.get('contact') == 'project' else 'free contacts'}, alpha {c['alpha']:g})"
    head = c.get("head", "latent")
    if head == "latent" and result.get("head_training") == "gradient-matched":
        head = "gradient-matched latent"  # the head on z after Sobolev training (training/robustify.py)
    parts = [f"{head} head", "delta decoding" if c["delta_decoding"] else "paper decoding",
             "contact-consistent" if c.get("contact") == "project" else "free contacts",
             f"{c.get('loss', 'bce')} alpha {c['alpha']:g}"]
    beta = result.get("beta")
    return "latent-AM (" + (f"beta {beta:g}, " if beta is not None else "") + ", ".join(parts) + ")"


def _cell(rates: dict, key: str) -> str:
    r = rates[key]
    lo, hi = r["ci95"]
    return f"{100 * r['rate']:.1f} ({100 * lo:.1f}-{100 * hi:.1f})"


def _pct(rates: dict, key: str) -> str:
    return f"{100 * rates[key]['rate']:.1f}" if key in rates else "-"


def format_compact(results: list[dict[str, Any]]) -> str:
    """Table I as the paper prints it (success, feasible, both), one row per setting, the strict and the
    paper's readings side by side with the paper's numbers; the headline (strict success & feasible) with
    its 95 % Wilson interval. `format_table` has every column."""
    head = ("| setting | strict: success & feasible (95 % CI) | strict: success / feasible | fooled | "
            "paper's reading: success / feasible / both | the paper: success / feasible / both |")
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for res in results:
        strict, loose = res["strict"]["rates"], res["loose"]["rates"]
        paper = PAPER.get(res["method"], {})
        theirs = " / ".join(f"{100 * paper[k]:.1f}" for k in ("success", "feasible", "success_and_feasible")) \
            if paper else "-"
        lines.append(f"| {describe(res)} | **{_cell(strict, 'success_and_feasible')}** | "
                     f"{_pct(strict, 'success')} / {_pct(strict, 'feasible')} | {_pct(strict, 'fooled')} | "
                     f"{_pct(loose, 'success')} / {_pct(loose, 'feasible')} / {_pct(loose, 'success_and_feasible')} | "
                     f"{theirs} |")
    return "\n".join(lines)


def format_table(results: list[dict[str, Any]]) -> str:
    margins = [int(round(100 * k)) for k in MARGINS]
    lines = ["Table I (success = CoM in the support polygon shrunk by k % of its area at the final step; "
             "95 % Wilson intervals)", ""]
    head = "| method | reading | " + " | ".join(f"k={m}%" for m in margins) + \
           " | region label | no slip | g_b ok | kinematic | dynamic | success & feasible | fooled | paper success / feasible / both |"
    lines += [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for res in results:
        for reading in ("strict", "loose"):
            r = res[reading]["rates"]
            paper = PAPER.get(res["method"], {})
            cells = [_cell(r, f"success_{m}") for m in margins]
            cells.append(_cell(r, "oracle_final"))
            cells += [_cell(r, k) if k in r else "-" for k in ("no_slip", "gravity_consistent")]
            cells += [_cell(r, "kinematic"), _cell(r, "dynamic"), _cell(r, "success_and_feasible")]
            cells.append(_cell(r, "fooled") if "fooled" in r else "-")
            cells.append(f"{100 * paper.get('success', float('nan')):.1f} / {100 * paper.get('feasible', float('nan')):.1f}"
                         f" / {100 * paper.get('success_and_feasible', float('nan')):.1f}" if reading == "loose" else "")
            lines.append(f"| {describe(res)} | {reading} | " + " | ".join(cells) + " |")
    lines.append("")
    for res in results:
        d = res["strict"]["distributions"]
        lines.append(f"{describe(res)} (strict): max joint speed median {d['max_speed']['p50']:.2f}, p99 "
                     f"{d['max_speed']['p99']:.2f}, max {d['max_speed']['p100']:.2f} rad/s; max acceleration median "
                     f"{d['max_acceleration']['p50']:.1f} rad/s^2"
                     + (f"; max foot slip median {100 * d['max_slip']['p50']:.2f} cm" if "max_slip" in d else ""))
    return "\n".join(lines)
