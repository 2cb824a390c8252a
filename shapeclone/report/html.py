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
import logging
import os
import platform
import shutil
import time
from collections.abc import Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import InputError
from .stats import Comparison, write_rows_csv

log = logging.getLogger(__name__)


VERSIONED_PACKAGES = ("shapeclone", "numpy", "scipy", "matplotlib", "trimesh", "manifold3d", "pydantic", "scikit-image")
IMAGE_MIME = {"png": "image/png", "svg": "image/svg+xml"}
#: what a report folder holds; all of it is replaced when a report is overwritten
REPORT_FILES = ("index.html", "manifest.json", "comparison.json", "config.yaml")
REPORT_DIRS = ("figures", "tables")
VERDICT_LIST_MAX = 25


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
    return (
        f'<div class="table-scroll"><table id="table-{html.escape(table_id)}" class="report-table" data-rows="{len(rows)}">{cap}'
        f"<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>"
    )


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

        if callable(fig):  # a section plugin's figure, built now
            fig = fig()
        if fig is None:
            return
        paths = save_figure(fig, self.out_dir / "figures" / name, self.formats)
        self.add_image(name, paths, caption)

    def add_image(self, name: str, paths: dict[str, Path], caption: str) -> None:
        self.figures[name] = paths
        embed = paths.get("png") or paths.get("svg")
        links = " ".join(
            f'<a href="figures/{p.name}">{fmt}</a>' for fmt, p in paths.items() if p.parent == self.out_dir / "figures"
        )
        self.parts.append(
            f'<figure id="figure-{html.escape(name)}"><img data-figure="{html.escape(name)}" '
            f'alt="{html.escape(caption)}" src="{data_uri(embed)}">'
            f"<figcaption>{html.escape(caption)} {links}</figcaption></figure>"
        )


_STYLE = """
body{font-family:sans-serif;max-width:1300px;margin:1em auto;padding:0 1em;color:#222}
table.report-table{border-collapse:collapse;font-size:12px;margin:0.5em 0 1.5em 0}
table.report-table td,table.report-table th{border:1px solid #bbb;padding:2px 6px;text-align:right}
table.report-table th{background:#eee}caption{text-align:left;font-weight:bold;padding:4px 0}
.table-scroll{overflow-x:auto}figure{display:inline-block;margin:0.5em}img{max-width:100%}pre{background:#f6f6f6;padding:0.5em}
#verdict{border:2px solid;border-radius:6px;padding:0.6em 1em;margin:1em 0}#verdict h2{margin:0 0 0.4em 0;font-size:1.2em}
#verdict.matched{border-color:#2e7d32;background:#edf7ee}#verdict.unmatched{border-color:#c62828;background:#fdeeee}
#verdict ul{margin:0.2em 0 0.6em 0;font-size:13px}#verdict p{margin:0.3em 0}
"""

_CHECK_SCRIPT = """<script>
function shapecloneImageCheck(){var imgs=document.images,broken=0;
for(var i=0;i<imgs.length;i++){if(!imgs[i].complete||imgs[i].naturalWidth===0){broken++;}}
var el=document.getElementById('image-check');el.setAttribute('data-images',imgs.length);
el.setAttribute('data-broken',broken);el.setAttribute('data-tables',document.querySelectorAll('table.report-table').length);
el.textContent=imgs.length+' images, '+broken+' not decoded';}
window.addEventListener('load',shapecloneImageCheck);
</script>"""


@contextmanager
def _heartbeat(what: str):
    """INFO lines at the start and end of one group of figures (rendering takes seconds)."""
    t0 = time.perf_counter()
    log.info("report: %s ...", what)
    yield
    log.info("report: %s done in %.1f s", what, time.perf_counter() - t0)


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
            raise InputError(
                f"write_report: extra_sections[{i}] must be a dict with a 'title' and any of "
                f"'text', 'html', 'tables' (name -> rows), 'figures' (name -> image path); got {sec!r}"
            )
        out.append(dict(sec))
    return out


def existing_report(out_dir: Path) -> Path | None:
    """The first report file ``out_dir`` already holds (None: no report there)."""
    return next((out_dir / f for f in REPORT_FILES if (out_dir / f).exists()), None)


def prepare_folder(out_dir: Path, overwrite: bool) -> None:
    """Refuse a folder that holds a report unless ``overwrite``; then remove every file of the old
    report, so nothing stale (figures, config.yaml) survives."""
    found = existing_report(out_dir)
    if found is not None and not overwrite:
        raise InputError(
            f"{out_dir} already holds a report ({found.name}); pass --force (shapeclone compare) or "
            f"overwrite=True to replace it, or choose another folder"
        )
    for name in REPORT_FILES:
        (out_dir / name).unlink(missing_ok=True)
    for name in REPORT_DIRS:
        if (out_dir / name).is_dir():
            shutil.rmtree(out_dir / name)
    (out_dir / "figures").mkdir(parents=True, exist_ok=True)
    (out_dir / "tables").mkdir(parents=True, exist_ok=True)


def config_yaml(config: Mapping[str, Any] | str) -> str:
    """The run's config as YAML that loads back to the same mapping (YAML text is parsed first)."""
    if isinstance(config, str):
        try:
            data = yaml.safe_load(config) if config.strip() else {}
        except yaml.YAMLError as exc:
            raise InputError(f"write_report: config is not valid YAML: {exc}") from None
        if not isinstance(data, Mapping):
            raise InputError(f"write_report: config must be a mapping (or its YAML text), got {type(data).__name__}")
    else:
        data = json.loads(json.dumps(dict(config), default=str))  # plain types only: safe_dump refuses others
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def _format_item(e: Mapping[str, Any]) -> str:
    v, (lo, hi), unit = e["value"], e["band"], e["unit"]
    if unit == "p":
        return f"{e['figure']}: p = {v:.2g} (rejected below {lo:g})"
    u = " %" if unit == "%" else ""
    band = f"±{hi:.3g}{u}" if lo is not None and hi is not None and np.isclose(-lo, hi) else f"[{lo:.3g}, {hi:.3g}]{u}"
    return f"{e['figure']}: {v:+.3g}{u} (noise band {band})"


def _item_list(entries: list[Mapping[str, Any]]) -> str:
    shown = "".join(f"<li>{html.escape(_format_item(e))}</li>" for e in entries[:VERDICT_LIST_MAX])
    more = (
        f"<li>… and {len(entries) - VERDICT_LIST_MAX} more (all in comparison.json)</li>"
        if len(entries) > VERDICT_LIST_MAX
        else ""
    )
    return f"<ul>{shown}{more}</ul>"


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def verdict_box(verdict: Mapping[str, Any], labels: tuple[str, str]) -> str:
    """The box at the top of the report: matched, or which figures are outside / rejected."""
    conf, out, rej = verdict["confidence"], verdict["outside"], verdict["rejected"]
    alpha = 100 * (1 - conf)
    nb, nk = verdict["tested_bands"], verdict["tested_ks"] + verdict.get("tested_ad", 0)
    if verdict["matched"]:
        head = f"Matched: {labels[1]} like {labels[0]} within sampling noise"
    else:
        head = (
            f"Not matched: {_count(len(out), 'figure')} beyond the {100 * conf:.0f} % noise band, "
            f"{_count(len(rej), 'distribution test')} rejected (KS, Anderson-Darling)"
        )
    parts = [
        f'<div id="verdict" class="{"matched" if verdict["matched"] else "unmatched"}" '
        f'data-matched="{str(bool(verdict["matched"])).lower()}"><h2>{html.escape(head)}</h2>',
        f"<p>{nb} figures (descriptor means and standard deviations, Pearson correlations, section figures) were "
        f"tested against their {100 * conf:.0f} % two-sample noise bands and {_count(nk, 'distribution test')} "
        f"(KS and Anderson-Darling per descriptor) at {alpha:.0f} %. Chance alone, with {labels[1]} exactly like {labels[0]}, would put about {alpha / 100 * nb:.1f} "
        f"figures outside and reject about {alpha / 100 * nk:.1f} distribution tests.</p>",
    ]
    if out:
        parts.append(f"<p><b>Outside their noise band ({len(out)}):</b></p>" + _item_list(out))
    if rej:
        parts.append(f"<p><b>Rejected by KS or Anderson-Darling at {alpha:.0f} % ({len(rej)}):</b></p>" + _item_list(rej))
    return "".join(parts) + "</div>"


def _add_section_content(page: _Page, sec_id: str, section: Any) -> None:
    """A section plugin's SectionContent: text, tables, figures (built now)."""
    page.section(sec_id, section.title)
    if section.text:
        page.text(section.text)
    for name, rows in section.tables.items():
        page.table(name, list(rows), section.captions.get(name, name.replace("_", " ")))
    for name, fig in section.figures.items():
        caption = section.captions.get(name, name)
        if callable(fig):
            page.figure(name, fig, caption)
        else:
            _add_image_file(page, name, Path(fig), section.title)


def _add_image_file(page: _Page, name: str, path: Path, title: str) -> None:
    if not path.exists() or path.suffix.lstrip(".").lower() not in IMAGE_MIME:
        raise InputError(
            f"write_report: section {title!r} figure {name!r}: {path} is not a PNG or SVG file; pass an existing .png or .svg"
        )
    page.add_image(name, {path.suffix.lstrip(".").lower(): path}, name)


def _plugin_sections(page: _Page, comp: Comparison, placement: str) -> None:
    for plugin, contribution in comp.contributions.items():
        for k, section in enumerate(contribution.sections):
            if section.placement == placement:
                with _heartbeat(f"section {section.title!r}"):
                    _add_section_content(page, f"section-{plugin}-{k}", section)


def _summary_step(page: _Page, comp: Comparison) -> None:
    la, lb = comp.labels
    page.section("summary", "Summary")
    page.text(
        f"{lb} (n={comp.sizes[lb]}) compared with {la} (n={comp.sizes[la]}) on {len(comp.columns)} descriptors. "
        f"Errors are signed: 100·({lb} − {la})/|{la}|. The noise band is the |error| that sampling noise alone "
        f"exceeds in {100 * (1 - comp.settings['confidence']):.0f} % of draws of two samples of these sizes from "
        f"{la} ({comp.settings['n_boot']} resamples); an error inside it is indistinguishable from chance."
    )
    page.table("summary", comp.summary_table(), "Means, standard deviations and section figures against their noise bands")
    _plugin_sections(page, comp, "summary")


def _descriptor_step(page: _Page, comp: Comparison) -> None:
    from . import figures as F

    la = comp.labels[0]
    page.section("descriptors", "Descriptor statistics")
    page.text(
        f"Means, sample standard deviations and medians; two-sample Kolmogorov–Smirnov test; Wasserstein-1 "
        f"distance; {la}'s {100 * comp.settings['confidence']:.0f} % BCa bootstrap intervals of mean and std."
    )
    page.table("descriptors", comp.descriptor_table(), "Per-descriptor statistics")
    page.section("distributions", "Distributions")
    with _heartbeat(f"{len(comp.columns)} histograms"):
        for c in comp.columns:
            page.figure(f"histogram_{c}", F.histogram_figure(comp, c), f"Distribution of {c}")


def _correlation_step(page: _Page, comp: Comparison, threshold: float) -> None:
    from . import figures as F

    if not comp.correlation:
        return
    page.section("correlation", "Correlations")
    page.text(
        f"Pearson and Spearman matrices and their change {comp.labels[1]} − {comp.labels[0]}; each pair's noise "
        f"band is the {100 * comp.settings['confidence']:.0f} % quantile of |change| between two samples of these "
        f"sizes drawn from {comp.labels[0]}."
    )
    with _heartbeat("correlation figures"):
        for m in comp.correlation:
            page.figure(
                f"correlation_{m}", F.correlation_figure(comp, m), f"{m.capitalize()} correlation matrices and difference"
            )
        fig = F.scatter_figure(comp, threshold)
        if fig is not None:
            page.figure("scatter_pairs", fig, f"Pairs with |Pearson r| > {threshold} in {comp.labels[0]}")
    page.table("correlations", comp.correlation_table(), "Every pair: correlations, change and its noise band")


def _gallery_step(page: _Page, comp: Comparison, shapes_a: Sequence | None, shapes_b: Sequence | None, size: int) -> None:
    if not (shapes_a or shapes_b):
        return
    from .render import gallery_figure

    la, lb = comp.labels
    page.section("gallery", "Gallery")
    page.text("Principal frame (a along x, c along z), same view and same scale for every shape.")
    with _heartbeat("gallery"):
        page.figure("gallery", gallery_figure(shapes_a or [], shapes_b or [], comp.labels, size), f"{la} (top) and {lb} (bottom)")


def _extra_step(page: _Page, extra: list[dict[str, Any]]) -> None:
    for i, sec in enumerate(extra):
        page.section(f"extra-{i}", str(sec["title"]))
        if sec.get("text"):
            page.text(str(sec["text"]))
        if sec.get("html"):
            page.raw(str(sec["html"]))
        for name, rows in (sec.get("tables") or {}).items():
            page.table(f"extra{i}_{name}", list(rows), str(name))
        for name, path in (sec.get("figures") or {}).items():
            _add_image_file(page, f"extra{i}_{name}", Path(path), str(sec["title"]))


def _provenance_step(
    page: _Page, comp: Comparison, seed: int | None, timings: Mapping[str, float] | None, config_text: str | None
) -> None:
    page.section("provenance", "Run, configuration and versions")
    prov = [
        {"key": "generated", "value": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")},
        {"key": "seed", "value": "" if seed is None else str(seed)},
        {"key": "length unit", "value": comp.length_unit or "(none given)"},
        *({"key": f"setting {k}", "value": str(v)} for k, v in comp.settings.items()),
    ]
    page.table("run", prov, "Run")
    page.table("versions", [{"package": k, "version": v} for k, v in package_versions().items()], "Package versions")
    if timings:
        page.table("timings", [{"step": k, "seconds": float(v)} for k, v in timings.items()], "Timings")
    if comp.notes:
        page.raw('<ul id="notes">' + "".join(f"<li>{html.escape(n)}</li>" for n in comp.notes) + "</ul>")
    if config_text is not None:
        write_atomic(page.out_dir / "config.yaml", config_text)
        page.raw(f'<pre id="config">{html.escape(config_text)}</pre>')


def _write_outputs(page: _Page, comp: Comparison, verdict: Mapping[str, Any], title: str) -> Path:
    out_dir = page.out_dir
    comp.to_json(out_dir / "comparison.json")
    comp.to_csv(out_dir / "tables")
    manifest = {
        "figures": {
            k: {f: str(p.relative_to(out_dir)) if p.is_relative_to(out_dir) else str(p) for f, p in v.items()}
            for k, v in page.figures.items()
        },
        "tables": sorted(page.tables),
        "sections": [s for s, _ in page.contents],
    }
    write_atomic(out_dir / "manifest.json", json.dumps(manifest, indent=1))
    contents = "".join(f'<li><a href="#{s}">{html.escape(t)}</a></li>' for s, t in page.contents)
    listing = f'<script type="application/json" id="report-manifest">{json.dumps(manifest)}</script>'
    doc = (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{_STYLE}</style></head><body><h1>{html.escape(title)}</h1>"
        + verdict_box(verdict, comp.labels)
        + '<p id="image-check" data-images="" data-broken="">image check pending</p>'
        f'<ul id="contents">{contents}</ul>' + "".join(page.parts) + listing + _CHECK_SCRIPT + "</body></html>"
    )
    index = out_dir / "index.html"
    write_atomic(index, doc)  # last, whole or not at all: a report with an index.html is complete
    return index


def write_atomic(path: Path, text: str) -> Path:
    """``text`` to ``path`` through a temporary file and a rename: a failure (a full disk) leaves no partial file."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_report(
    comparison: Comparison,
    out_dir: str | Path,
    shapes_a: Sequence | None = None,
    shapes_b: Sequence | None = None,
    config: Mapping[str, Any] | str | None = None,
    seed: int | None = None,
    timings: Mapping[str, float] | None = None,
    extra_sections: Any = None,
    formats: Sequence[str] = ("png",),
    title: str = "shapeclone: proof of likeness",
    correlation_threshold: float = 0.3,
    gallery_size: int = 5,
    overwrite: bool = False,
) -> Path:
    """Write the report folder for ``comparison`` into ``out_dir``; returns the path of index.html.

    ``shapes_a``/``shapes_b``: optional `Shape` lists for the gallery (first ``gallery_size`` of
    each). ``config`` (a mapping, or its YAML text) is shown as YAML and saved as ``config.yaml``.
    ``timings``: name -> seconds. ``extra_sections``: a list of dicts ``{"title", "text"?, "html"?
    (trusted fragment), "tables"? (name -> rows), "figures"? (name -> PNG/SVG path)}``, or a mapping
    title -> text. A folder that already holds a report is refused unless ``overwrite``, which
    replaces every file of the old report.
    """
    formats = tuple(formats)
    bad = [f for f in formats if f not in IMAGE_MIME]
    if bad or not formats:
        raise InputError(f"write_report: formats must be a non-empty subset of {', '.join(IMAGE_MIME)}, got {formats!r}")
    extra = _normalise_sections(extra_sections)
    config_text = config_yaml(config) if config is not None else None
    out_dir = Path(out_dir)
    prepare_folder(out_dir, overwrite)
    page = _Page(out_dir, formats)
    t0 = time.perf_counter()
    _summary_step(page, comparison)
    _descriptor_step(page, comparison)
    _plugin_sections(page, comparison, "body")
    _correlation_step(page, comparison, correlation_threshold)
    _gallery_step(page, comparison, shapes_a, shapes_b, gallery_size)
    _extra_step(page, extra)
    _provenance_step(page, comparison, seed, timings, config_text)
    index = _write_outputs(page, comparison, comparison.verdict(), title)
    log.info("report: %s written in %.1f s", index, time.perf_counter() - t0)
    return index
