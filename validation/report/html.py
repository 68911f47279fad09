"""The HTML report: ``DIR/index.html`` (one page, no external resources), ``DIR/images/*.png``
and ``DIR/summary.json`` (the same results as data).

The page has a summary table (one row per comparison: scene × engine × shading, metrics,
verdict) and per comparison the test image (hover it to see the reference in its place),
the reference, an error heat map with its colour scale and the fail threshold marked, the
FLIP map, a map of the attribution regions, the per-term and per-region errors, the
separate "missing shadows" line, the tolerances and where they came from, how each
reference was obtained, the render plan and stats, and the timings. It only presents
:class:`validation.suite.runner.TaskResult` data; nothing is computed here but colours.
"""

from __future__ import annotations

import html
import json
import math
import os
import re
from pathlib import Path
from string import Template

import numpy as np

from shadecheck.shading.folders import make_folders
from shadecheck.shading.image_io import atomic_write, png_preview, write_png_rgb8

TEMPLATE = Path(__file__).parent / "templates" / "report.html"
HEAT_COLORMAP = "inferno"
FLIP_COLORMAP = "magma"  # FLIP's own convention
REGION_COLOURS = {  # background, interior, edge, shadowed (validation.comparison.compare.REGION_CODES)
    0: (40, 40, 40), 1: (170, 170, 170), 2: (240, 200, 40), 3: (60, 110, 220),
}
FAILING_COLOUR = (230, 30, 30)
SCALE_STEPS = 12  # colour stops of a CSS gradient colour bar


def _esc(x) -> str:
    return html.escape(str(x), quote=True)


def _colormap(name: str):
    from matplotlib import colormaps

    return colormaps[name]


def colorize(values: np.ndarray, vmax: float, cmap: str) -> np.ndarray:
    """(H, W) values in [0, vmax] to (H, W, 3) uint8 through a matplotlib colour map (saturating)."""
    scaled = np.clip(np.nan_to_num(values, nan=0.0, posinf=vmax) / (vmax if vmax > 0 else 1.0), 0, 1)
    rgba = _colormap(cmap)(scaled)
    return (rgba[..., :3] * 255 + 0.5).astype(np.uint8)


def heat_scale_max(error: np.ndarray, fail: float) -> float:
    """Top of the heat map's scale: the 99.9th percentile, at least 2 × fail (one outlier can't darken the rest)."""
    finite = error[np.isfinite(error)]
    top = float(np.percentile(finite, 99.9)) if finite.size else 0.0
    return max(2.0 * fail, top, 1e-6)


def colour_bar(cmap: str, vmax: float, fail: float | None = None) -> str:
    """An HTML colour bar (CSS gradient) with ticks at 0, ``fail`` and ``vmax``."""
    cm = _colormap(cmap)
    stops = ", ".join(
        "rgb({},{},{}) {:.1f}%".format(*(int(c * 255 + 0.5) for c in cm(i / (SCALE_STEPS - 1))[:3]),
                                       100 * i / (SCALE_STEPS - 1))
        for i in range(SCALE_STEPS))
    mark = ""
    ticks = ['<span class="first" style="left:0">0</span>', f'<span class="last" style="left:100%">{vmax:.3g}</span>']
    if fail is not None and 0 < fail < vmax:
        pos = 100 * fail / vmax
        mark = f'<div class="failmark" style="left:{pos:.1f}%" title="fail threshold {fail:g}"></div>'
        if 12 < pos < 88:
            ticks.append(f'<span style="left:{pos:.1f}%">fail {fail:g}</span>')
    return (f'<div class="bar" style="background: linear-gradient(to right, {stops})">{mark}</div>'
            f'<div class="ticks">{"".join(ticks)}</div>')


def region_image(region_map: np.ndarray, error: np.ndarray, fail: float) -> np.ndarray:
    """The attribution regions in flat colours, failing pixels in red: (H, W, 3) uint8."""
    lut = np.array([REGION_COLOURS[i] for i in range(len(REGION_COLOURS))], np.uint8)
    img = lut[np.clip(region_map, 0, len(lut) - 1)]
    img[error > fail] = FAILING_COLOUR
    return img


def _slug(index: int, task) -> str:
    raw = f"{index:03d}-{task.scene}-{task.engine}-{task.shading or 'none'}"
    return re.sub(r"[^A-Za-z0-9._-]", "_", raw)


def _fmt(x, spec=".3g", none="–") -> str:
    if x is None:
        return none
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    return format(x, spec)


def _write_images(directory: Path, slug: str, result) -> dict[str, str]:
    """Write the PNGs of one comparison; return kind → path relative to ``directory``."""
    c = result.comparison
    out = {}

    def save(kind, rgb8):
        rel = f"images/{slug}-{kind}.png"
        write_png_rgb8(directory / rel, rgb8)
        out[kind] = rel

    if result.test_image is not None:
        save("test", png_preview(result.test_image.beauty)[0])
    if result.reference_image is not None:
        save("reference", png_preview(result.reference_image.beauty)[0])
    if getattr(result, "truth_image", None) is not None:
        save("truth", png_preview(result.truth_image.beauty)[0])
    for prefix, comparison in (("", c), ("approximation-", c.approximation if c is not None else None)):
        if comparison is None:
            continue
        if comparison.error_map is not None:
            vmax = heat_scale_max(comparison.error_map, comparison.tolerances.fail)
            out[f"{prefix}heat_max"] = vmax
            save(f"{prefix}error", colorize(comparison.error_map, vmax, HEAT_COLORMAP))
            if comparison.region_map is not None:
                save(f"{prefix}regions", region_image(comparison.region_map, comparison.error_map,
                                                      comparison.tolerances.fail))
        if comparison.flip_map is not None:
            save(f"{prefix}flip", colorize(comparison.flip_map, 1.0, FLIP_COLORMAP))
    return out


def _summary_row(index: int, slug: str, r) -> str:
    c = r.comparison
    t = r.task
    cells = [
        f'<td data-v="{index}">{index}</td>',
        f'<td class="l"><a href="#{slug}">{_esc(r.scene_name or t.scene)}</a></td>',
        f'<td class="l">{_esc(t.engine)}</td>', f'<td class="l">{_esc(t.shading or "–")}</td>',
        f'<td class="l"><span class="status {r.status}">{r.status}</span></td>',
    ]
    if c is not None:
        b, tol = c.beauty, c.tolerances
        mostly = f"{c.attribution.dominant}" + (f" · {c.attribution.term}" if c.attribution.term else "")
        cells += [
            f'<td data-v="{b.percent_over_fail}">{b.percent_over_fail:.3g} ({tol.failpercent:g})</td>',
            f'<td data-v="{_fmt(b.max_error, "g", "1e99")}">{_fmt(b.max_error)} ({_fmt(tol.hardfail, "g")})</td>',
            f'<td>{b.rmse:.3g}</td>',
            f'<td data-v="{_fmt(b.psnr, "g", "1e99") if math.isfinite(b.psnr) else 1e99}">{_fmt(b.psnr, ".1f")}</td>',
            f'<td>{_fmt(b.flip_mean, ".4f")}</td>',
            f'<td class="l" title="{_esc(c.attribution.cause)}">{_esc(mostly) if c.attribution.significant else "–"}'
            + (f' <span title="{_esc(c.matches_line())}">→ {_esc(next((m["name"] for m in c.matches if m["passed"]), "no match"))}</span>'
               if c.matches is not None else "") + '</td>',
        ]
        a = c.approximation
        if a is not None:
            where = f"{a.attribution.dominant}" + (f" · {a.attribution.term}" if a.attribution.term else "")
            cells += [f'<td data-v="{a.beauty.percent_over_fail}">{a.beauty.percent_over_fail:.3g}</td>',
                      f'<td>{a.beauty.rmse:.3g}</td>',
                      f'<td class="l" title="{_esc(a.attribution.cause)}">'
                      f'{_esc(where) if a.attribution.significant else "–"}</td>']
        else:
            cells += ['<td>–</td>', '<td>–</td>', '<td class="l">–</td>']
    else:
        cells += ['<td>–</td>'] * 5 + [f'<td class="l" title="{_esc(r.message)}">{_esc(r.message[:60])}</td>']
        cells += ['<td>–</td>', '<td>–</td>', '<td class="l">–</td>']
    cells.append(f'<td>{_fmt(r.timings.get("test_render"), ".2f")}</td>')
    return f'<tr class="{r.status}" data-id="{_esc(t.id)}">{"".join(cells)}</tr>'


def _matches_table(c) -> str:
    """What the failing image matches instead (validation.suite.identify), best first."""
    rows = "".join(
        f"<tr class='{'pass' if m['passed'] else 'fail'}'><td class='l'>{_esc(m['name'])}</td>"
        f"<td>{_fmt(m['max_error'])}</td><td>{m['percent_over_fail']:.3g}</td>"
        f"<td class='l'>{'passes' if m['passed'] else 'fails'}</td><td class='l'>{_esc(m['explanation'])}</td></tr>"
        for m in c.matches)
    stats = c.identification or {}
    note = (f"{stats.get('judged', 0)} of at most {stats.get('bound', 0)} candidates judged"
            f"{', stopped at an exact match' if stats.get('stopped_at_exact_match') else ''}; "
            f"{stats.get('identical_references', 0)} gave a reference identical to another")
    return (f"<p class='cause'><b>Identified:</b> {_esc(c.matches_line())}</p>"
            "<table><tr><th class='l'>other model reference</th><th>max error</th><th>% &gt; fail</th>"
            f"<th class='l'>gate</th><th class='l'>what it means</th></tr>{rows}</table>"
            f"<p class='small'>{_esc(note)}</p>")


def _metrics_table(c) -> str:
    head = ("<tr><th class='l'>layer</th><th>RMSE</th><th>PSNR dB</th><th>max |Δ|</th><th>mean rel</th>"
            "<th>p99</th><th>max error</th><th>% &gt; fail</th><th>FLIP</th><th>negative px</th>"
            "<th>ref max</th><th>test max</th></tr>")
    rows = []
    for name, m in [("beauty", c.beauty)] + list(c.terms.items()):
        rows.append(
            f"<tr><td class='l'>{name}</td><td>{m.rmse:.3g}</td><td>{_fmt(m.psnr, '.1f')}</td>"
            f"<td>{_fmt(m.max_abs)}</td><td>{m.mean_rel:.3g}</td><td>{_fmt(m.p99)}</td><td>{_fmt(m.max_error)}</td>"
            f"<td>{m.percent_over_fail:.3g}</td><td>{_fmt(m.flip_mean, '.4f')}</td><td>{m.negative_pixels}</td>"
            f"<td>{m.reference_max:.3g}</td><td>{m.test_max:.3g}</td></tr>")
    return f"<table>{head}{''.join(rows)}</table>"


def _attribution_table(c) -> str:
    terms = sorted({t for r in c.attribution.regions.values() for t in r.term_error})
    head = ("<tr><th class='l'>region</th><th>pixels</th><th>% of image</th><th>share of error</th>"
            "<th>failing px</th><th>share of failing</th><th>RMSE</th><th>max error</th>"
            + "".join(f"<th>mean {t} error</th>" for t in terms) + "</tr>")
    rows = []
    for name, r in c.attribution.regions.items():
        bold = " style='font-weight:700'" if name == c.attribution.dominant and c.attribution.significant else ""
        rows.append(
            f"<tr{bold}><td class='l'>{name}</td><td>{r.pixels}</td><td>{r.percent_of_image:.2f}</td>"
            f"<td>{100 * r.error_share:.1f} %</td><td>{r.failing_pixels}</td><td>{100 * r.failing_share:.1f} %</td>"
            f"<td>{r.rmse:.3g}</td><td>{_fmt(r.max_error)}</td>"
            + "".join(f"<td>{r.term_error.get(t, 0):.3g}</td>" for t in terms) + "</tr>")
    return f"<table>{head}{''.join(rows)}</table>"


def _figure(src: str, caption: str, alt: str, extra: str = "", width: int | None = None) -> str:
    w = f' width="{width}"' if width else ""
    style = f' style="width:{width}px"' if width else ""  # colour bar and caption as wide as the image
    return (f'<figure{style}><img src="{_esc(src)}" alt="{_esc(alt)}"{w}>{extra}'
            f'<figcaption>{caption}</figcaption></figure>')


def _display_width(c) -> int:
    # Small test images are shown enlarged (pixelated), large ones at 1:1 up to 320 px.
    return int(max(160, min(320, c.width * max(1, 256 // max(1, c.width)))))


def _panel(images: dict, prefix: str, c, width: int, against: str, *, caption: str, task,
           shown: str = "test", shown_caption: str | None = None) -> str:
    """One comparison's figures: the ``shown`` image (hover: ``against`` in its place), ``against``, the
    heat map with its colour scale, the FLIP map (or why there is none) and the attribution regions."""
    figs = []
    ref = images.get(against)
    if shown in images:
        swap = (f'<div class="swap"><img class="test" src="{images[shown]}" alt="{shown} image" width="{width}">'
                + (f'<img class="ref" src="{ref}" alt="{against} image (shown on hover)" width="{width}">'
                   if ref else "") + "</div>")
        what = shown_caption or f"test: {_esc(task.engine)} {_esc(task.shading or '')}"
        figs.append(f'<figure style="width:{width}px">{swap}<figcaption>{what} '
                    f'(hover: {against} in its place)</figcaption></figure>')
    if ref:
        figs.append(_figure(ref, caption, f"{against} image", width=width))
    if f"{prefix}error" in images:
        figs.append(_figure(images[f"{prefix}error"], "error heat map (threshold error, linear scale; blue mark = fail)",
                            f"{prefix}error heat map", colour_bar(HEAT_COLORMAP, images[f"{prefix}heat_max"],
                                                                   c.tolerances.fail), width=width))
    if f"{prefix}flip" in images:
        figs.append(_figure(images[f"{prefix}flip"],
                            f"FLIP map ({c.beauty.flip_mode}), mean {_fmt(c.beauty.flip_mean, '.4f')}",
                            f"{prefix}FLIP error map", colour_bar(FLIP_COLORMAP, 1.0), width=width))
    elif c.beauty.flip_mean is None:
        figs.append(f'<figure style="width:{width}px" class="noflip"><figcaption>No FLIP map: not computed. '
                    "With <code>--flip auto</code> (the default) only the approximation and failing verdicts "
                    "compute it (a passing verdict's FLIP is at rounding level: at most 9e-5 on the library); "
                    "<code>--flip all</code> computes every one.</figcaption></figure>")
    if f"{prefix}regions" in images:
        legend = ('<div class="legend small">' + "".join(
            f'<span class="sw" style="background:rgb{REGION_COLOURS[i]}"></span>{n}'
            for i, n in enumerate(("background", "interior", "edge", "shadowed")))
            + f'<span class="sw" style="background:rgb{FAILING_COLOUR}"></span>over fail</div>')
        figs.append(_figure(images[f"{prefix}regions"], "attribution regions", f"{prefix}attribution regions",
                            legend, width=width))
    return f'<div class="images">{"".join(figs)}</div>'


def _detail(index: int, slug: str, r, images: dict) -> str:
    t = r.task
    title = f"{index}. {_esc(r.scene_name or t.scene)} · {_esc(t.engine)} · {_esc(t.shading or '–')}"
    parts = [f'<section class="cmp {r.status}" id="{slug}"><h3>{title} — '
             f'<span class="status {r.status}">{r.status}</span></h3>']
    if r.description:
        parts.append(f'<p class="small">{_esc(r.description)}</p>')
    c = r.comparison
    if c is None:
        parts.append(f"<p>{_esc(r.message)}</p>")
        if r.traceback:
            parts.append(f"<details><summary>traceback</summary><pre>{_esc(r.traceback)}</pre></details>")
        parts.append("</section>")
        return "\n".join(parts)
    parts.append(f'<p>{_esc(c.summary(with_cause=False))}</p>')
    if c.matches is not None:
        parts.append(_matches_table(c))
    if c.passed:
        parts.append(f'<p class="cause">{_esc(c.attribution.cause)}</p>')
    elif c.attribution.significant:
        parts.append(f'<p class="cause">Error mostly in <b>{c.attribution.dominant}</b> pixels: '
                     f'{_esc(c.attribution.cause)}</p>')
    if c.attribution.worst.get("error"):
        from shadecheck.validation.comparison.compare import describe_worst

        parts.append(f'<p class="small">Worst pixel: {_esc(describe_worst(c.attribution.worst))}</p>')
    if c.failures:
        parts.append('<ul class="failures">' + "".join(f"<li>{_esc(f)}</li>" for f in c.failures) + "</ul>")
    width = _display_width(c)
    mode = t.shading or "–"
    parts.append(f"<h3>Is {_esc(t.engine)} computing {_esc(mode)} shading correctly? "
                 "<span class='small'>(against what the mode and the pipeline conventions should give)</span></h3>")
    if c.labels.get("conventions"):
        parts.append(f"<p class='small'>Pipeline conventions: profile <b>{_esc(c.labels['conventions'])}</b> "
                     "(<code>shadecheck profiles</code> lists what each profile computes).</p>")
    parts.append(_panel(images, "", c, width, "reference", caption=f"reference: what {mode} should compute"
                        if t.shading else ("reference: raytrace, with shadow rays" if c.reference_has_shadows
                                           else "reference: raytrace, local illumination"), task=t))
    if c.exempt_pixels or c.labels.get("ties"):
        parts.append(f"<p class='small'>{c.exempt_pixels} pixels at edge ties were not judged: their centre "
                     "lies on an edge within the pipeline's precision, where either side is right "
                     f"({_esc(c.labels.get('ties') or 'exact ties')}).</p>")
    parts.append("<h4>Errors per layer</h4>" + _metrics_table(c))
    parts.append("<h4>Attribution</h4>" + _attribution_table(c))
    parts += _approximation_part(c, images, width, t)
    parts += _run_part(r, c)
    parts.append("</section>")
    return "\n".join(parts)


def _approximation_part(c, images: dict, width: int, t) -> list[str]:
    """The second question's section (how far the mode is from the truth), or the shadows' separate line."""
    parts: list[str] = []
    mode = t.shading or "–"
    a = c.approximation
    if a is not None:
        gate = ("a gate: the scene's [approximation_budget]" if a.gated
                else "information, not part of the verdict")
        equation = a.labels.get("truth") or "textbook"
        truth = ("per-pixel Phong" if equation == "textbook"
                 else f"the {_esc(equation)} equation per pixel")
        parts.append(f"<section class='approximation'><h3>How far is {_esc(mode)} from the truth? "
                     f"<span class='small'>({gate}; the truth: {truth} with shadows, the scene's "
                     "sampling)</span></h3>")
        parts.append(f"<p>{_esc(a.cost_line(with_cause=False))}</p>")
        if a.truth_distance is not None:
            d = a.truth_distance
            parts.append(f"<p class='truth-distance'>What the pipeline's own equation changes: {_esc(d.describe())} "
                         f"(RMSE {d.rmse:.3g}, max {d.max_abs:.3g}; the {_esc(d.label)} truth against the textbook "
                         "model's, both with shadows).</p>")
        if a.attribution.significant:
            parts.append(f'<p class="cause">Mostly <b>{a.attribution.dominant}</b> pixels: '
                         f'{_esc(a.attribution.cause)}</p>')
        if a.gated and a.failures:
            parts.append('<ul class="failures">' + "".join(f"<li>{_esc(f)}</li>" for f in a.failures) + "</ul>")
        parts.append(_panel(images, "approximation-", a, width, "truth", caption="truth: raytrace, with shadow rays",
                            task=t, shown="reference",
                            shown_caption=f"what {_esc(mode)} computes (the model reference)"))
        parts.append("<h4>Errors per layer</h4>" + _metrics_table(a))
        parts.append("<h4>Attribution</h4>" + _attribution_table(a))
        if a.shadow_effect is not None:
            parts.append(f'<p class="shadow"><b>Shadows:</b> {_esc(a.shadow_effect.describe())}</p>')
        parts.append("</section>")
    elif c.shadow_effect is not None:
        parts.append(f'<p class="shadow"><b>Shadows (separate line, not in the verdict):</b> '
                     f'{_esc(c.shadow_effect.describe())}</p>')
    return parts


def _run_part(r, c) -> list[str]:
    """Tolerances and where they came from, the references, the timings and the render plans."""
    parts: list[str] = []
    origin = ", ".join(f"{k}: {v}" for k, v in c.tolerances.origin.items())
    parts.append(f"<p><b>Tolerances:</b> {_esc(c.tolerances.describe())} <span class='small'>({_esc(origin)})</span></p>")
    if r.references:
        parts.append("<p><b>References:</b></p><ul>" + "".join(
            f"<li>{_esc(ref.message)}</li>" for ref in r.references) + "</ul>")
    timing = ", ".join(f"{k} {v:.3f} s" for k, v in r.timings.items())
    parts.append(f"<p><b>Timings:</b> {_esc(timing)}; compare itself {c.seconds:.3f} s</p>")
    plan = {"test": {k: r.test.get(k) for k in ("engine", "plan", "stats", "settings", "notes")},
            "reference": [{"variant": ref.variant, "plan": ref.metadata.get("plan"),
                           "stats": ref.metadata.get("stats"), "settings": ref.metadata.get("settings")}
                          for ref in r.references]}
    parts.append("<details><summary>render plan and stats (test and reference)</summary>"
                 f"<pre>{_esc(json.dumps(plan, indent=1, sort_keys=True, default=str))}</pre></details>")
    return parts


def _notes_section(notes: list[str]) -> str:
    """What the run said about its references and sweeps, folded under the summary table: one line per reference
    rendered (60 and more on the built-in library) must not push the verdict and the table off the first screen."""
    if not notes:
        return ""
    items = "".join(f"<li>{_esc(n)}</li>" for n in notes)
    return (f"<details id='notes'><summary>Notes on the references and the run ({len(notes)})</summary>"
            f"<ul class='small'>{items}</ul></details>")


def _defaults_table() -> str:
    from shadecheck.validation.comparison.tolerances import DEFAULTS

    rows = "".join(f"<tr><td class='l'>{m}</td><td>{t.fail:g}</td><td>{t.failpercent:g}</td><td>{t.hardfail:g}</td>"
                   f"<td>{_fmt(t.flip, 'g')}</td></tr>" for m, t in DEFAULTS.items())
    return ("<table><tr><th class='l'>shading</th><th>fail</th><th>failpercent</th><th>hardfail</th><th>flip</th></tr>"
            f"{rows}</table>")


def _crosscheck_table(crosschecks) -> str:
    if not crosschecks:
        return ""
    rows = "".join(f"<tr class='{x.status}'><td class='l'>{_esc(x.scene)}</td>"
                   f"<td class='l'><span class='status {x.status}'>{x.status}</span></td>"
                   f"<td class='l'>{_esc(x.message)}</td></tr>" for x in crosschecks)
    return ("<h2>Mitsuba cross-check (diffuse term)</h2><table id='crosscheck'><tr><th class='l'>scene</th>"
            f"<th class='l'>status</th><th class='l'>result</th></tr>{rows}</table>")


def _cost_section(costs, directory: Path) -> str:
    """The accuracy-versus-time sweeps of ``validate --cost``: plot, slopes and frontier per scene."""
    if not costs:
        return ""
    parts = ["<h2>What accuracy costs in time</h2>"]
    for c in costs:
        slopes = ", ".join(f"{_esc(m)} {v:+.2f}" for m, v in c.slopes.items()) or "none fitted"
        frontier = ", ".join(f"{_esc(m.method)} {_esc(m.setting)}" for m in c.pareto())
        below = c.analytic_below_sampled()
        img = ""
        if c.plot_path:
            rel = os.path.relpath(c.plot_path, directory)
            img = f"<img class='cost' src='{_esc(rel)}' alt='error against time, {_esc(c.scene)}'>"
        parts.append(
            f"<h3>{_esc(c.scene)} ({c.width}×{c.height})</h3>{img}"
            f"<p class='small'>convergence slopes (d log error / d log samples): {slopes}<br>"
            f"Pareto frontier: {frontier}"
            + ("" if below is None else f"<br>analytic estimator below sampled at equal time: {'yes' if below else 'no'}")
            + "</p>")
    return "\n".join(parts)


def _turntable_section(series, directory: Path, failures: list[str]) -> str:
    """``validate --turntable``: the plot of both errors over the frames and one row per series."""
    if not series:
        return ""
    from shadecheck.validation.suite.turntable import plot_turntable

    plot_turntable(series, directory / "images" / "turntable.png")
    rows = []
    for s in series:
        passed = sum(st == "pass" for st in s.status)
        mean = lambda xs: _fmt(float(np.mean([x for x in xs if x is not None])) if any(  # noqa: E731
            x is not None for x in xs) else None)
        rows.append(f"<tr><td class='l'>{_esc(s.scene)}</td><td class='l'>{_esc(s.engine)}</td>"
                    f"<td class='l'>{_esc(s.shading or '–')}</td><td>{passed} / {len(s.status)}</td>"
                    f"<td>{mean(s.implementation)}</td><td>{mean(s.implementation_change)}</td>"
                    f"<td>{mean(s.approximation)}</td><td>{_fmt(s.swimming)}</td></tr>")
    fail_list = ("<ul class='failures'>" + "".join(f"<li>{_esc(f)}</li>" for f in failures) + "</ul>") if failures else ""
    return (f"<h2>Turntable: transformation dependence over {len(series[0].angles)} frames</h2>"
            "<p class='small'>Every object turned about the vertical through its centre, camera and lights fixed. "
            "Implementation error: against what the mode should compute (a correct rasterizer stays at rounding "
            "level); approximation error: against the truth; swimming: the mean change of the approximation's "
            "error image from one frame to the next.</p>"
            "<img class='cost' src='images/turntable.png' alt='errors over the turntable frames'>"
            "<table><tr><th class='l'>scene</th><th class='l'>engine</th><th class='l'>shading</th><th>frames passed</th>"
            "<th>implementation RMSE</th><th>its change</th><th>approximation RMSE</th><th>swimming</th></tr>"
            + "".join(rows) + "</table>" + fail_list)


def write_report(directory: str | Path, results: list, crosschecks: list = (), *, data: dict | None = None,
                 title: str = "shadecheck validate", notes: list[str] = (), costs: list = (),
                 turntable: list = ()) -> Path:
    """Write ``index.html``, ``images/`` and ``summary.json`` into ``directory``.

    Parameters
    ----------
    results : list of validation.suite.runner.TaskResult
    crosschecks : list of validation.suite.runner.CrosscheckOutcome
    costs : list of validation.performance.cost.CostResult
        Sweeps of ``validate --cost``, their plots already written inside ``directory``.
    data : dict, optional
        What ``summary.json`` holds (default :func:`validation.suite.runner.summary` of the results).
    notes : list of str
        Lines shown under the verdict (references re-rendered, engines missing, …).

    Returns
    -------
    Path of ``index.html``
    """
    from shadecheck.validation.suite.runner import counts, exit_code, summary

    directory = Path(directory)
    make_folders(directory)
    data = data if data is not None else summary(results, crosschecks)
    rows, details = [], []
    for i, r in enumerate(results, 1):
        slug = _slug(i, r.task)
        images = _write_images(directory, slug, r)
        rows.append(_summary_row(i, slug, r))
        details.append(_detail(i, slug, r, images))
    c = counts(results)
    frame_failures = list((data.get("turntable") or {}).get("frame_failures", []))
    code = exit_code(results, crosschecks) or (1 if frame_failures else 0)
    problems = ", ".join(f"{n} {s}" for s, n in c.items() if n and s in ("fail", "error"))
    problems += "".join(f", cross-check {x.scene}: {x.status}" for x in crosschecks if x.status in ("fail", "error"))
    if frame_failures:
        problems += f", {len(frame_failures)} turntable frames fail"
    if code == 0:
        verdict = "PASS — every comparison that could run passed"
        if c["unavailable"]:
            verdict += f" ({c['unavailable']} could not run here: engine unavailable)"
    elif problems:
        verdict = "FAIL — " + problems.lstrip(", ")
    else:
        verdict = "FAIL — no comparison could run (every engine is unavailable here)"
    meta = (f"{len(results)} comparisons: " + ", ".join(f"{n} {s}" for s, n in c.items())
            + f" · created {_esc(data.get('created', ''))} on {_esc(data.get('host', ''))}"
            + (f" · {data['seconds']:.1f} s" if data.get("seconds") else "")
            + (f" · store {_esc(data['store'])}" if data.get("store") else "")
            + (" · options " + ", ".join(f"<code>{_esc(k)}={_esc(v)}</code>" for k, v in data["options"].items())
               if data.get("options") else ""))
    notes_html = _notes_section(list(notes))
    page = Template(TEMPLATE.read_text(encoding="utf-8")).substitute(
        title=_esc(title), verdict_class="pass" if code == 0 else "fail", verdict_text=_esc(verdict),
        meta=meta, notes=notes_html, summary_rows="\n".join(rows), crosscheck=_crosscheck_table(crosschecks),
        cost=_cost_section(costs, directory), defaults=_defaults_table(), details="\n".join(details),
        turntable=_turntable_section(list(turntable), directory, frame_failures))
    index = directory / "index.html"
    atomic_write(index, lambda tmp: Path(tmp).write_text(page, encoding="utf-8"))
    text = json.dumps(data, indent=1, sort_keys=True, allow_nan=False)
    atomic_write(directory / "summary.json", lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return index
