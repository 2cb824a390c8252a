"""`write_report`: figures, tables and one self-contained ``index.html`` for a `Comparison`.

Figures are ``matplotlib.figure.Figure`` objects saved through the Agg/SVG canvases, never through
pyplot, so no display is needed and the caller's pyplot backend is left alone.

Folder layout: ``index.html`` (every figure embedded as a base64 data URI, every table inline),
``figures/NAME.{png,svg}``, ``tables/NAME.csv``, ``comparison.json`` and, when given,
``config.yaml``. The page carries a tiny script that writes the number of images that failed to
decode into ``#image-check`` (``data-broken``), so a headless browser can verify the rendering.
"""
from __future__ import annotations

import base64
import datetime as _dt
import html
import importlib.metadata
import json
import platform
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from ..errors import InputError
from .stats import Comparison, write_rows_csv
from .thesis import THESIS_SAMPLE_SIZES


VERSIONED_PACKAGES = ("shapeclone", "numpy", "scipy", "matplotlib", "trimesh", "manifold3d", "pydantic", "scikit-image")
IMAGE_MIME = {"png": "image/png", "svg": "image/svg+xml"}


def package_versions(names: Sequence[str] = VERSIONED_PACKAGES) -> dict[str, str]:
    out = {"python": platform.python_version()}
    for n in names:
        try:
            out[n] = importlib.metadata.version(n)
        except importlib.metadata.PackageNotFoundError:
            out[n] = "not installed"
    return out


def _cell(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "–" if not np.isfinite(v) else f"{v:.4g}"
    return html.escape(str(v))


def html_table(table_id: str, rows: list[dict[str, Any]], caption: str = "") -> str:
    """One <table> with a header row from the union of the rows' keys."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{_cell(r.get(c, ''))}</td>" for c in cols) + "</tr>" for r in rows)
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return (f'<div class="table-scroll"><table id="table-{html.escape(table_id)}" class="report-table" data-rows="{len(rows)}">{cap}'
            f"<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>")


def data_uri(path: Path) -> str:
    mime = IMAGE_MIME[path.suffix.lstrip(".").lower()]
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


class _Page:
    """Collects sections, figures and tables; knows what it lists so the contents can be checked."""

    def __init__(self, out_dir: Path, formats: Sequence[str]) -> None:
        self.out_dir, self.formats = out_dir, tuple(formats)
        self.parts: list[str] = []
        self.figures: dict[str, dict[str, Path]] = {}
        self.tables: dict[str, list[dict[str, Any]]] = {}
        self.contents: list[tuple[str, str]] = []

    def section(self, sec_id: str, title: str) -> None:
        self.contents.append((sec_id, title))
        self.parts.append(f'<h2 id="{sec_id}">{html.escape(title)}</h2>')

    def text(self, text: str) -> None:
        self.parts.append(f"<p>{html.escape(text)}</p>")

    def raw(self, fragment: str) -> None:
        self.parts.append(fragment)

    def table(self, name: str, rows: list[dict[str, Any]], caption: str = "") -> None:
        self.tables[name] = rows
        write_rows_csv(self.out_dir / "tables" / f"{name}.csv", rows)
        self.parts.append(html_table(name, rows, caption))

    def figure(self, name: str, fig, caption: str) -> None:
        from .figures import save_figure

        if fig is None:
            return
        paths = save_figure(fig, self.out_dir / "figures" / name, self.formats)
        self.add_image(name, paths, caption)

    def add_image(self, name: str, paths: dict[str, Path], caption: str) -> None:
        self.figures[name] = paths
        embed = paths.get("png") or paths.get("svg")
        links = " ".join(f'<a href="figures/{p.name}">{fmt}</a>' for fmt, p in paths.items()
                         if p.parent == self.out_dir / "figures")
        self.parts.append(f'<figure id="figure-{html.escape(name)}"><img data-figure="{html.escape(name)}" '
                          f'alt="{html.escape(caption)}" src="{data_uri(embed)}">'
                          f"<figcaption>{html.escape(caption)} {links}</figcaption></figure>")


_STYLE = """
body{font-family:sans-serif;max-width:1300px;margin:1em auto;padding:0 1em;color:#222}
table.report-table{border-collapse:collapse;font-size:12px;margin:0.5em 0 1.5em 0}
table.report-table td,table.report-table th{border:1px solid #bbb;padding:2px 6px;text-align:right}
table.report-table th{background:#eee}caption{text-align:left;font-weight:bold;padding:4px 0}
.table-scroll{overflow-x:auto}figure{display:inline-block;margin:0.5em}img{max-width:100%}pre{background:#f6f6f6;padding:0.5em}
"""

_CHECK_SCRIPT = """<script>
function shapecloneImageCheck(){var imgs=document.images,broken=0;
for(var i=0;i<imgs.length;i++){if(!imgs[i].complete||imgs[i].naturalWidth===0){broken++;}}
var el=document.getElementById('image-check');el.setAttribute('data-images',imgs.length);
el.setAttribute('data-broken',broken);el.setAttribute('data-tables',document.querySelectorAll('table.report-table').length);
el.textContent=imgs.length+' images, '+broken+' not decoded';}
window.addEventListener('load',shapecloneImageCheck);
</script>"""


def _normalise_sections(extra_sections: Any) -> list[dict[str, Any]]:
    if extra_sections is None:
        return []
    if isinstance(extra_sections, Mapping):
        extra_sections = [{"title": t, **(v if isinstance(v, Mapping) else {"text": str(v)})} for t, v in extra_sections.items()]
    from .mechanics import is_mechanics_result, mechanics_section

    out = []
    for i, sec in enumerate(extra_sections):
        if isinstance(sec, Mapping) and is_mechanics_result(sec):  # a Simulator.run_many result
            sec = mechanics_section(sec)
        if not isinstance(sec, Mapping) or "title" not in sec:
            raise InputError(f"write_report: extra_sections[{i}] must be a dict with a 'title' and any of "
                             f"'text', 'html', 'tables' (name -> rows), 'figures' (name -> image path); got {sec!r}")
        out.append(dict(sec))
    return out


def write_report(comparison: Comparison, out_dir: str | Path, shapes_a: Sequence | None = None,
                 shapes_b: Sequence | None = None, config: Mapping[str, Any] | None = None, seed: int | None = None,
                 timings: Mapping[str, float] | None = None, extra_sections: Any = None,
                 formats: Sequence[str] = ("png", "svg"), title: str = "shapeclone: proof of likeness",
                 correlation_threshold: float = 0.3, gallery_size: int = 5) -> Path:
    """Write the report folder for ``comparison`` into ``out_dir``; returns the path of index.html.

    ``shapes_a``/``shapes_b``: optional `Shape` lists for the gallery (first ``gallery_size`` of
    each). ``config`` is shown as YAML and saved as ``config.yaml``. ``timings``: name -> seconds.
    ``extra_sections``: a list of dicts ``{"title", "text"?, "html"? (trusted fragment),
    "tables"? (name -> rows), "figures"? (name -> PNG/SVG path)}``, or a mapping title -> text.
    """
    from . import figures as F

    formats = tuple(formats)
    bad = [f for f in formats if f not in IMAGE_MIME]
    if bad or not formats:
        raise InputError(f"write_report: formats must be a non-empty subset of {', '.join(IMAGE_MIME)}, got {formats!r}")
    out_dir = Path(out_dir)
    (out_dir / "figures").mkdir(parents=True, exist_ok=True)
    (out_dir / "tables").mkdir(parents=True, exist_ok=True)
    comp, (la, lb) = comparison, comparison.labels
    page = _Page(out_dir, formats)
    extra = _normalise_sections(extra_sections)

    page.section("summary", "Summary")
    page.text(f"{lb} (n={comp.sizes[lb]}) compared with {la} (n={comp.sizes[la]}) on {len(comp.columns)} descriptors. "
              f"Errors are signed: 100·({lb} − {la})/|{la}|. The noise column is the |error| that sampling noise alone "
              f"exceeds in {100 * (1 - comp.settings['confidence']):.0f} % of draws of two samples of these sizes from "
              f"{la} ({comp.settings['n_boot']} resamples); an error below it is indistinguishable from chance. "
              f"Thesis GSC 2.0 figures: {THESIS_SAMPLE_SIZES['clones']} clones vs {THESIS_SAMPLE_SIZES['parents']} parents.")
    page.table("thesis_table4_mean_errors", comp.thesis_table("mean"), "Mean errors (thesis Table 4 alongside)")
    page.table("thesis_table5_std_errors", comp.thesis_table("std"), "Standard-deviation errors (thesis Table 5 alongside)")

    page.section("descriptors", "Descriptor statistics")
    page.text(f"Means, sample standard deviations and medians; two-sample Kolmogorov–Smirnov test; Wasserstein-1 "
              f"distance; {la}'s {100 * comp.settings['confidence']:.0f} % BCa bootstrap intervals of mean and std.")
    page.table("descriptors", comp.descriptor_table(), "Per-descriptor statistics")
    page.section("distributions", "Distributions (thesis Figs 8–11)")
    for c in comp.columns:
        page.figure(f"histogram_{c}", F.histogram_figure(comp, c), f"Distribution of {c}")

    if comp.gradation:
        page.section("gradation", "Gradation (thesis Fig. 12)")
        page.text(f"Percentage passing by {comp.gradation_weighting}; Cu = D60/D10, Cc = D30²/(D60·D10) "
                  f"(the thesis printed D30/(D60·D10), a slip). Thesis figures are by count on the grain diameter.")
        page.table("gradation", comp.gradation_table(), "Characteristic diameters and coefficients")
        for c in comp.gradation:
            page.figure(f"gradation_{c}", F.gradation_figure(comp, c), f"Gradation curve of {c}")

    if comp.correlation:
        page.section("correlation", "Correlations")
        for m in comp.correlation:
            page.figure(f"correlation_{m}", F.correlation_figure(comp, m), f"{m.capitalize()} correlation matrices and difference")
        fig = F.scatter_figure(comp, correlation_threshold)
        if fig is not None:
            page.figure("scatter_pairs", fig, f"Pairs with |Pearson r| > {correlation_threshold} in {la}")
        page.table("correlations", comp.correlation_table(), "Every pair: correlations and difference")

    if shapes_a or shapes_b:
        from .render import gallery_figure

        page.section("gallery", "Gallery (thesis Fig. 13)")
        page.text("Principal frame (a along x, c along z), same view and same scale for every shape.")
        page.figure("gallery", gallery_figure(shapes_a or [], shapes_b or [], comp.labels, gallery_size),
                    f"{la} (top) and {lb} (bottom)")

    for i, sec in enumerate(extra):
        page.section(f"extra-{i}", str(sec["title"]))
        if sec.get("text"):
            page.text(str(sec["text"]))
        if sec.get("html"):
            page.raw(str(sec["html"]))
        for name, rows in (sec.get("tables") or {}).items():
            page.table(f"extra{i}_{name}", list(rows), str(name))
        for name, path in (sec.get("figures") or {}).items():
            path = Path(path)
            if not path.exists() or path.suffix.lstrip(".").lower() not in IMAGE_MIME:
                raise InputError(f"write_report: extra section {sec['title']!r} figure {name!r}: {path} is not a "
                                 f"PNG or SVG file; pass an existing .png or .svg")
            page.add_image(f"extra{i}_{name}", {path.suffix.lstrip(".").lower(): path}, str(name))

    page.section("provenance", "Run, configuration and versions")
    prov = [{"key": "generated", "value": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")},
            {"key": "seed", "value": "" if seed is None else str(seed)},
            *({"key": f"setting {k}", "value": str(v)} for k, v in comp.settings.items())]
    page.table("run", prov, "Run")
    page.table("versions", [{"package": k, "version": v} for k, v in package_versions().items()], "Package versions")
    if timings:
        page.table("timings", [{"step": k, "seconds": float(v)} for k, v in timings.items()], "Timings")
    if comp.notes:
        page.raw("<ul id=\"notes\">" + "".join(f"<li>{html.escape(n)}</li>" for n in comp.notes) + "</ul>")
    if config is not None:
        text = yaml.safe_dump(json.loads(json.dumps(config, default=str)), sort_keys=False)
        (out_dir / "config.yaml").write_text(text)
        page.raw(f'<pre id="config">{html.escape(text)}</pre>')

    comp.to_json(out_dir / "comparison.json")
    comp.to_csv(out_dir / "tables")
    manifest = {"figures": {k: {f: str(p.relative_to(out_dir)) if p.is_relative_to(out_dir) else str(p)
                                for f, p in v.items()} for k, v in page.figures.items()},
                "tables": sorted(page.tables), "sections": [s for s, _ in page.contents]}
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=1))

    contents = "".join(f'<li><a href="#{s}">{html.escape(t)}</a></li>' for s, t in page.contents)
    listing = (f'<script type="application/json" id="report-manifest">{json.dumps(manifest)}</script>')
    doc = (f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
           f"<style>{_STYLE}</style></head><body><h1>{html.escape(title)}</h1>"
           f'<p id="image-check" data-images="" data-broken="">image check pending</p>'
           f'<ul id="contents">{contents}</ul>' + "".join(page.parts) + listing + _CHECK_SCRIPT + "</body></html>")
    index = out_dir / "index.html"
    index.write_text(doc, encoding="utf-8")
    return index
