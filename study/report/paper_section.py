"""Section 4, the page: the paper reproduction (verdicts, claim statistics, the D = 1.5
balance, amplitude conventions, the default study as a steady-state check, the seed table, the
paper cases' histories) and the claims on one dataset; statistics from :mod:`.claims`."""

from __future__ import annotations

import pandas as pd

from gearsweep.study.dataset.read import Data, find_conventions, find_steady
from gearsweep.study.figures import paper as figures_paper
from gearsweep.study.paper import claims, seed_claims, verdicts
from gearsweep.study.report.histories import history_sections
from gearsweep.study.report.readings import readings_section, variants_section
from gearsweep.study.report.render import Report, Section, table


def claims_on_dataset(
    rep: Report,
    sec: Section,
    d: Data,
    *,
    n_boot: int,
    seed: int,
    stem: str,
    what: str,
    threshold: float = verdicts.THRESHOLD,
) -> pd.DataFrame | None:
    """The paper's claims evaluated on the cells of ``d`` at the paper's operating points."""
    frames = claims.censor_settling(claims.case_frames(d), d)
    if not frames:
        return None
    tab = claims.evaluate(
        frames,
        n_boot=n_boot,
        seed=seed,
        threshold=threshold,
        label=claims.steady_label(d),
        claims=claims.primary_claims(),
        paired=tuple(frames) if claims.paired(d) else (),
    )
    groups = verdicts.group_verdicts(tab)
    rep.csv(groups, f"{stem}_verdicts")
    csv = rep.csv(claims.with_json_medians(tab), stem)
    fig = figures_paper.claims_figure(
        frames,
        tab.assign(stat=tab["column"]),
        d.units,
        title=f"{d.name}: the paper's claims on its cells at the paper's operating points",
    )
    rep.add(
        sec,
        "claims_dataset.html",
        what=what,
        d=d,
        cases=", ".join(map(str, frames)),
        m=d.model,
        drawn=", ".join(d.drawn_axes) or "none",
        groups=table(groups),
        claims=table(claims.effect_table(tab, d.units), digits=3, classes="small"),
        fig=rep.figure(fig, stem),
        csv=csv,
    )
    return groups


def _claims(
    rep: Report, sec: Section, cases: dict[int, Data], n_boot: int, seed: int, threshold: float
) -> dict:
    first = next(iter(cases.values()))
    frames = {c: claims.censor_settling({c: d.frame}, d)[c] for c, d in cases.items()}
    units = first.units
    label = claims.steady_label(first)
    paired = tuple(c for c, d in cases.items() if claims.paired(d))
    tab = claims.evaluate(
        frames, n_boot=n_boot, seed=seed, threshold=threshold, label=label, paired=paired
    )
    groups = verdicts.group_verdicts(tab)
    rep.csv(groups, "paper_verdicts")
    primary = tab[tab["primary"]]
    csv = rep.csv(claims.with_json_medians(tab), "paper_claims")
    fig = figures_paper.claims_figure(
        frames,
        primary.assign(stat=primary["column"]),
        units,
        title="Paper claims: statistic per D over the Monte Carlo "
        "replicates (boxes: quartiles; whiskers 1.5 IQR)",
    )
    sens = tab[~tab["primary"]]
    cross = seed_claims.evaluate_cross(
        frames, n_boot=n_boot, seed=seed, threshold=threshold, steady_label=label
    )
    if len(cross):
        rep.csv(cross, "paper_cross_claims")
    keys = ["claim", "case", "column", "verdict"]
    quoted = tab[tab["claim"].isin(seed_claims.QUOTED)].assign(case=lambda f: f["case"].map(str))
    if len(cross):  # the cross-case claims are the seed's too
        quoted = pd.concat([quoted[keys], cross.assign(case=cross["cases"])[keys]])
    tests = verdicts.distinct_tests(quoted)
    rep.csv(tests, "paper_tests")
    rep.add(
        sec,
        "paper_claims.html",
        n_boot=n_boot,
        band=verdicts.NULL_BAND,
        threshold=threshold,
        thresholds=verdicts.THRESHOLDS,
        label=label,
        groups=table(groups),
        tests=table(tests, classes="small"),
        tally=tests["verdict"].value_counts().to_dict(),
        n_tests=len(tests),
        n_claims=len(quoted),
        primary=table(claims.effect_table(primary, units), digits=3, classes="small"),
        fig=rep.figure(fig, "paper_claims"),
        csv=csv,
        sensitivity=table(claims.effect_table(sens, units), digits=3, classes="small")
        if len(sens)
        else None,
    )
    return {"claims": tab, "groups": groups, "cross": cross, "tests": tests}


def _quoted(rep: Report, sec: Section, result: dict) -> None:
    """The seed's claims in its own words, with the statistic, window, effect and verdict."""
    q = seed_claims.quoted_table(result["claims"], result.get("cross"), result.get("balance"))
    csv = rep.csv(q, "paper_quoted_claims")
    rep.add(
        sec,
        "paper_quoted.html",
        quoted=table(q, digits=3, classes="small"),
        csv=csv,
        contradictions=table(claims.contradictions_table(), classes="small"),
    )
    result["quoted"] = q


def _balance(rep: Report, sec: Section, cases: dict[int, Data], n_boot: int, seed: int) -> dict:
    frames = {c: d.frame for c, d in cases.items()}
    bal = verdicts.balance(frames, n_boot=n_boot, seed=seed)
    context = {
        "bal": bal,
        "level": verdicts.BALANCE_LEVEL,
        "components": ", ".join(f"case {c} {s}" for c, s in bal.get("components", [])),
        "scores": None,
    }
    if "score" in bal:
        btab = claims.balance_table(bal)
        rep.csv(btab, "paper_balance")
        context["scores"] = table(btab)
        fig = figures_paper.balance_figure(
            bal, title="D = 1.5 balance: combined normalised score (lower is better)"
        )
        context["fig"] = rep.figure(fig, "paper_balance")
    rep.add(sec, "paper_balance.html", **context)
    return bal


def _conventions(rep, sec, cases, primary, *, conventions_arg, n_boot, seed, threshold) -> dict:
    """The amplitude conventions: the roughness table and the simulated comparison."""
    first = next(iter(cases.values()))
    result = {}
    amp = claims.amplitude_table(first)
    if amp is not None:
        rep.csv(amp, "amplitude_conventions")
    context = {"amp": amp, "conv": None}
    if amp is not None:
        context["amp_table"] = table(claims.amplitude_shown(amp), digits=3)
    conv = find_conventions(cases, conventions_arg)
    conv_tab = claims.convention_claims(conv, n_boot, seed, threshold) if conv is not None else None
    if conv_tab is not None:
        result["conventions"] = conv_tab
        csv = rep.csv(claims.with_json_medians(conv_tab), "paper_conventions_claims")
        rows = claims.convention_rows(conv_tab, primary, first.model.get("wm_amplitude"))
        gv = claims.convention_groups(conv_tab)
        result["conventions_groups"] = gv
        rep.csv(gv, "paper_conventions_verdicts")
        context.update(
            conv=conv,
            csv=csv,
            n_div=int(conv.frame["diverged"].sum()),
            rows=table(rows, digits=3, classes="small"),
            groups=table(gv),
        )
    rep.add(sec, "paper_conventions.html", **context)
    return result


def _seed_table(rep: Report, sec: Section) -> None:
    rows, shown = claims.seed_tables()
    rep.csv(rows, "seed_table")
    rep.add(sec, "paper_seed.html", seed_table=table(shown, digits=7))


def _case_histories(rep: Report, cases: dict[int, Data]) -> None:
    for c in sorted(cases):
        d = cases[c]
        sub = rep.section(f"Paper {verdicts.CASES[c]['title']}: time histories and spectra")
        history_sections(
            rep, d, prefix=f"paper_case{c}_", title=verdicts.CASES[c]["title"], section=sub
        )
        if d.hist is not None:
            peaks = claims.startup_peaks(d)
            rep.csv(peaks, f"paper_case{c}_startup_peaks")
            rep.add(
                sub,
                "paper_peaks.html",
                ramp=d.ramp(),
                peaks=table(peaks[claims.PEAK_COLUMNS]),
            )


def paper_section(
    rep: Report,
    cases: dict[int, Data],
    *,
    n_boot: int,
    seed: int,
    conventions_arg: str | None,
    threshold: float = verdicts.THRESHOLD,
) -> dict:
    """The paper-reproduction section and the paper cases' history sections; returns the
    claims, verdicts and balance (and the convention and steady-state verdicts where found)."""
    sec = rep.section("Paper reproduction")
    have = sorted(cases)
    first = cases[have[0]]
    rep.add(
        sec,
        "paper_intro.html",
        cases=[(c, cases[c]) for c in have],
        missing=[c for c in verdicts.CASES if c not in cases],
        warnings=claims.case_warnings(cases),
        m=first.model,
        rq_um=float(first.model.get("roughness_rms_pinion", 0)) * 1e6,
        b0_um=float(first.model.get("backlash", first.setting("backlash") or 0)) * 1e6,
        e1_um=float(first.model.get("te_amplitude", 0)) * 1e6,
    )
    result = _claims(rep, sec, cases, n_boot, seed, threshold)
    result["balance"] = _balance(rep, sec, cases, n_boot, seed)
    _quoted(rep, sec, result)
    result.update(readings_section(rep, sec, first, n_boot=n_boot, seed=seed, threshold=threshold))
    result.update(variants_section(rep, sec, cases, n_boot=n_boot, seed=seed, threshold=threshold))
    primary = result["claims"][result["claims"]["primary"]]
    result.update(
        _conventions(
            rep,
            sec,
            cases,
            primary,
            conventions_arg=conventions_arg,
            n_boot=n_boot,
            seed=seed,
            threshold=threshold,
        )
    )
    steady = find_steady(first)
    if steady is not None:
        rep.add(sec, "heading.html", text="Steady-state check: the default study")
        g = claims_on_dataset(
            rep,
            sec,
            steady,
            n_boot=n_boot,
            seed=seed,
            stem="paper_steady",
            what="The default study's steady window",
            threshold=threshold,
        )
        if g is not None:
            result["steady_groups"] = g
    _seed_table(rep, sec)
    _case_histories(rep, cases)
    return result
