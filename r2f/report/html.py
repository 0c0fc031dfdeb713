"""``r2f report``: one self-contained HTML page over one or more evaluation folders.

An evaluation folder is what ``r2f eval --out DIR`` writes: ``episodes.jsonl``, ``summary.json``
and ``run.json`` (see :mod:`r2f.eval.runner`). The page inlines plotly.js (the minified copy that
the plotly package ships) and its own plain JavaScript, so it works offline from a file.

What it shows:

* per run: task, policy, encoder, preset, episodes, SR and SPL (the values of ``summary.json``
  when there is one) with bootstrap intervals, the outcome breakdown, time per episode and the
  step-time breakdown (mean over episodes of each episode's median ms per phase);
* per category: SR and SPL with 95% bootstrap intervals;
* every run after the first against the first, on the episodes both ran
  (:func:`r2f.report.stats.compare_runs`);
* a sortable, filterable episode table; a row links its replay image when
  ``DIR/replays/<episode id>/replay.png`` exists and shows the ``r2f replay`` command that writes
  exactly that file;
* distributions of SPL, steps and path-length ratio (executed / shortest path).

Outcomes: a record's ``outcome`` field is shown when present; otherwise the outcome is derived
(:func:`r2f.report.stats.outcome_of`) and the page says so.
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import logging
import math
import os
import shlex
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from r2f.eval.outcomes import finite_number
from r2f.eval.report import STEP_PHASES, summarize
from r2f.eval.runner import EPISODES_FILE, RUN_FILE, SUMMARY_FILE, read_records
from r2f.files import file_stem
from r2f.report.stats import BootstrapConfig, Interval, bootstrap_means, compare_runs, outcome_of
from r2f.report.stats import record_spl as _spl
from r2f.report.stats import record_success as _success

log = logging.getLogger(__name__)

__all__ = [
    "REPLAY_DIR",
    "ReportConfig",
    "RunData",
    "build_report",
    "load_run",
    "replay_command",
    "replay_folder",
    "write_report",
]

REPLAY_DIR = "replays"
"""Sub-folder of an evaluation folder where the report looks for ``<episode id>/replay.png``."""

"""Phases of ``step_ms`` stacked in the step-time plot (they add up to about ``total``)."""


@dataclass(frozen=True)
class ReportConfig:
    """Settings of the HTML report."""

    bootstrap: BootstrapConfig = field(default_factory=BootstrapConfig)
    """Resamples, confidence and seed of every interval on the page."""
    histogram_bins: int = 30
    """Bins of the distribution plots."""
    title: str = "r2f evaluation report"
    episodes_file: str | None = None
    """Episode file shown in the ``r2f replay`` commands (``run.json`` does not record it);
    None shows the placeholder ``EPISODES``."""


@dataclass
class RunData:
    """One evaluation folder, loaded."""

    name: str
    folder: Path
    records: list[dict[str, Any]]
    summary: dict[str, Any]
    run: dict[str, Any]
    summary_from_file: bool
    config: dict[str, Any] = field(default_factory=dict)
    """The folder's resolved ``config.yaml`` (written by ``r2f eval``), empty when absent."""


def load_run(folder: Path, name: str | None = None) -> RunData:
    """Read an evaluation folder (``episodes.jsonl`` required; ``summary.json``, ``run.json`` optional).

    Raises:
        ValueError: when the folder has no ``episodes.jsonl`` or holds no records.
    """
    folder = Path(folder)
    jsonl = folder / EPISODES_FILE
    if not jsonl.is_file():
        raise ValueError(f"{folder} is not an evaluation folder: it has no {EPISODES_FILE}")
    records = read_records(jsonl, repair=False)
    if not records:
        raise ValueError(f"{jsonl} holds no episode records")
    run = _read_json(folder / RUN_FILE)
    summary = _read_json(folder / SUMMARY_FILE)
    from_file = bool(summary)
    if not summary:
        summary = summarize(
            records,
            task=str(run.get("task", "objectnav")),
            policy=str(run.get("policy", "")),
            encoder=str(run.get("encoder", "")),
        )
    return RunData(name or folder.name, folder, records, summary, run, from_file, _read_yaml(folder))


def _read_yaml(folder: Path) -> dict[str, Any]:
    path = folder / "config.yaml"
    if not path.is_file():
        return {}
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML ({e})") from e
    return data if isinstance(data, dict) else {}


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    return data


def replay_folder(episode_id: Any, scene_id: Any = None) -> str:
    """Folder name of an episode's replay under ``DIR/replays``: its (scene, episode) identity
    made a file name (:func:`r2f.files.file_stem`), so episodes that share an id get a folder
    each; the episode id alone where no scene is known."""
    parts = (str(episode_id),) if scene_id is None else (str(scene_id), str(episode_id))
    return file_stem(*parts)


def _path_ratio(r: Mapping[str, Any]) -> float | None:
    pl, opt = finite_number(r.get("path_length")), finite_number(r.get("optimal_path_length"))
    if pl is None or opt is None or opt <= 0:
        return None
    return pl / opt


def _fmt_pct(x: float | None) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{100 * x:.1f}"


def _fmt_interval(iv: Interval) -> str:
    if iv.n == 0:
        return "–"
    return f"[{100 * iv.low:.1f}, {100 * iv.high:.1f}]"


def _fmt_signed(iv: Interval) -> str:
    if iv.n == 0:
        return "–"
    return f"{100 * iv.estimate:+.1f} [{100 * iv.low:+.1f}, {100 * iv.high:+.1f}]"


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _replay_command(run: RunData, episode_id: Any, config: ReportConfig, scene_id: Any = None) -> str:
    """The ``r2f replay`` command that writes this episode's ``replay.png`` where the report looks."""
    scene = [] if scene_id is None else ["--scene", str(scene_id)]
    folder = str(run.folder / REPLAY_DIR / replay_folder(episode_id, scene_id))
    if run.config:  # the run's own configuration reproduces the episode exactly
        args = ["r2f", "replay", "--config", str(run.folder / "config.yaml"), "--episode-id", str(episode_id)]
        args += [*scene, "--out", folder]
        return " ".join(shlex.quote(a) for a in args)
    meta = run.run
    args = [
        "r2f",
        "replay",
        "--episodes",
        config.episodes_file or "EPISODES",
        "--episode-id",
        str(episode_id),
        *scene,
        "--out",
        folder,
        "--policy",
        str(meta.get("policy") or run.summary.get("policy") or "r2f"),
    ]
    for key in ("planning", "max_steps"):
        if meta.get(key) is not None:
            args += [f"--{key.replace('_', '-')}", str(meta[key])]
    return " ".join(shlex.quote(a) for a in args)


def replay_command(
    run: RunData, episode_id: Any, config: ReportConfig | None = None, scene_id: Any = None
) -> str:
    """The ``r2f replay`` command that draws an episode of ``run`` (also used by ``r2f compare``)."""
    return _replay_command(run, episode_id, config or ReportConfig(), scene_id)


def _episode_rows(runs: Sequence[RunData], out_dir: Path, config: ReportConfig) -> list[list[Any]]:
    rows: list[list[Any]] = []
    for run in runs:
        for r in run.records:
            folder = replay_folder(r.get("episode_id"), r.get("scene_id"))
            png = run.folder / REPLAY_DIR / folder / "replay.png"
            link = os.path.relpath(png, out_dir) if png.is_file() else ""
            ratio = _path_ratio(r)
            rows.append(
                [
                    run.name,
                    str(r.get("scene_id", "")),
                    str(r.get("episode_id", "")),
                    str(r.get("object_category", "")),
                    outcome_of(r),
                    int(_success(r)),
                    round(_spl(r), 4),
                    int(r.get("steps") or 0),
                    None if ratio is None else round(ratio, 3),
                    None if finite_number(r.get("episode_s")) is None else round(float(r["episode_s"]), 2),
                    link,
                    _replay_command(run, r.get("episode_id"), config, r.get("scene_id")),
                ]
            )
    return rows


EPISODE_COLUMNS = [
    "run",
    "scene",
    "episode",
    "category",
    "outcome",
    "success",
    "SPL",
    "steps",
    "path ratio",
    "s",
    "replay",
    "command",
]


def _step_breakdown(records: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Mean over error-free records of each phase's per-episode median ms (``step_ms``)."""
    sums: dict[str, float] = {}
    counts: dict[str, int] = {}
    for r in records:
        if r.get("error") or not isinstance(r.get("step_ms"), Mapping):
            continue
        for k, v in r["step_ms"].items():
            f = finite_number(v)
            if f is not None:
                sums[k] = sums.get(k, 0.0) + f
                counts[k] = counts.get(k, 0) + 1
    return {k: sums[k] / counts[k] for k in sums}


def _runs_section(runs: Sequence[RunData], config: ReportConfig) -> str:
    head = (
        "<tr><th>run</th><th>task</th><th>policy</th><th>encoder</th><th>preset</th><th>episodes</th>"
        "<th>SR %</th><th>SR 95% CI</th><th>SPL %</th><th>SPL 95% CI</th><th>outcomes</th>"
        "<th>s / episode</th><th>ms / step</th><th>errors</th></tr>"
    )
    body = []
    for i, run in enumerate(runs):
        s = run.summary
        sr_iv, spl_iv = bootstrap_means(
            [[_success(r), _spl(r)] for r in run.records],
            config.bootstrap,
        )
        outcomes = Counter(outcome_of(r) for r in run.records)
        outcome_txt = ", ".join(f"{_e(k)}: {n}" for k, n in outcomes.most_common())
        sr, spl = finite_number(s.get("success_rate")), finite_number(s.get("spl"))
        preset = run.config.get("preset") or run.run.get("preset") or s.get("preset") or "–"
        body.append(
            f"<tr><td>{_e(run.name)}</td><td>{_e(s.get('task', '–'))}</td><td>{_e(s.get('policy', '–'))}</td>"
            f"<td>{_e(s.get('encoder', '–'))}</td><td>{_e(preset)}</td>"
            f"<td class='n-episodes'>{int(s.get('episodes', len(run.records)))}</td>"
            f"<td class='sr' id='sr-{i}' data-run='{_e(run.name)}'>{_fmt_pct(sr)}</td>"
            f"<td>{_fmt_interval(sr_iv)}</td>"
            f"<td class='spl' id='spl-{i}'>{_fmt_pct(spl)}</td><td>{_fmt_interval(spl_iv)}</td>"
            f"<td>{outcome_txt}</td><td>{float(s.get('mean_episode_s') or 0):.2f}</td>"
            f"<td>{float(s.get('mean_step_ms') or 0):.1f}</td><td>{int(s.get('errors') or 0)}</td></tr>"
        )
    derived = any("outcome" not in r for run in runs for r in run.records)
    note = (
        "<p class='note'>Outcomes: records without an <code>outcome</code> field are classified from what "
        "every record carries: <b>success</b>, <b>stopped (failure)</b> (STOP issued but not a success), "
        "<b>step budget</b> (no STOP before the budget ran out), <b>error</b>.</p>"
        if derived
        else ""
    )
    missing = [r.name for r in runs if not r.summary_from_file]
    if missing:
        note += (
            f"<p class='note'>No summary.json in {_e(', '.join(missing))}: SR and SPL recomputed from "
            "episodes.jsonl with the rules of r2f.eval.report.summarize.</p>"
        )
    return (
        f"<h2>Runs</h2><table class='grid' id='runs'>{head}{''.join(body)}</table>{note}"
        f"<p class='note'>Intervals: percentile bootstrap, {config.bootstrap.n_resamples} resamples, "
        f"seed {config.bootstrap.seed}. An errored episode counts as a failure with SPL 0.</p>"
    )


def _category_section(runs: Sequence[RunData], config: ReportConfig) -> str:
    rows = []
    for run in runs:
        by_cat: dict[str, list[Mapping[str, Any]]] = {}
        for r in run.records:
            by_cat.setdefault(str(r.get("object_category", "?")), []).append(r)
        for cat, recs in sorted(by_cat.items()):
            sr, spl = bootstrap_means([[_success(r), _spl(r)] for r in recs], config.bootstrap)
            rows.append(
                f"<tr><td>{_e(run.name)}</td><td>{_e(cat)}</td><td>{len(recs)}</td>"
                f"<td>{_fmt_pct(sr.estimate)}</td><td>{_fmt_interval(sr)}</td>"
                f"<td>{_fmt_pct(spl.estimate)}</td><td>{_fmt_interval(spl)}</td></tr>"
            )
    head = (
        "<tr><th>run</th><th>category</th><th>episodes</th><th>SR %</th><th>SR 95% CI</th>"
        "<th>SPL %</th><th>SPL 95% CI</th></tr>"
    )
    return f"<h2>Per category</h2><table class='grid' id='categories'>{head}{''.join(rows)}</table>"


def _comparison_section(runs: Sequence[RunData], config: ReportConfig) -> str:
    if len(runs) < 2:
        return ""
    base = runs[0]
    parts = [
        f"<h2>Paired comparison against {_e(base.name)}</h2>",
        "<p class='note'>Episodes paired by (scene_id, episode_id); differences are the other run minus "
        f"{_e(base.name)}, in percentage points, with paired bootstrap 95% intervals. Wins / losses / ties "
        "count episodes where the other run is better / worse / equal.</p>",
        "<table class='grid' id='paired'><tr><th>run</th><th>pairs</th><th>ΔSR [95% CI]</th>"
        "<th>SR wins / losses / ties</th><th>ΔSPL [95% CI]</th><th>SPL wins / losses / ties</th>"
        "<th>unpaired</th></tr>",
    ]
    tables = []
    for run in runs[1:]:
        c = compare_runs(base.records, run.records, config.bootstrap)
        parts.append(
            f"<tr><td>{_e(run.name)}</td><td>{c.n_pairs}</td><td>{_fmt_signed(c.success.difference)}</td>"
            f"<td>{c.success.wins} / {c.success.losses} / {c.success.ties}</td>"
            f"<td>{_fmt_signed(c.spl.difference)}</td><td>{c.spl.wins} / {c.spl.losses} / {c.spl.ties}</td>"
            f"<td>{c.only_a} only in {_e(base.name)}, {c.only_b} only in {_e(run.name)}</td></tr>"
        )
        rows_o = sorted({a for a, _ in c.transitions})
        cols_o = sorted({b for _, b in c.transitions})
        head = "".join(f"<th>{_e(o)}</th>" for o in cols_o)
        body = "".join(
            f"<tr><th>{_e(a)}</th>"
            + "".join(f"<td>{c.transitions.get((a, b), 0)}</td>" for b in cols_o)
            + "</tr>"
            for a in rows_o
        )
        tables.append(
            f"<h3>Outcome transitions: {_e(base.name)} (rows) → {_e(run.name)} (columns)</h3>"
            f"<table class='grid transitions'><tr><th></th>{head}</tr>{body}</table>"
        )
    parts.append("</table>")
    return "".join(parts) + "".join(tables)


def _figures(runs: Sequence[RunData], config: ReportConfig) -> list[tuple[str, str, dict[str, Any]]]:
    """(div id, title, plotly figure dict) of each plot."""

    def hist(values_of: Any, title: str, xlabel: str, div: str) -> tuple[str, str, dict[str, Any]]:
        data = []
        for run in runs:
            vals = [v for v in (values_of(r) for r in run.records) if v is not None]
            data.append(
                {
                    "type": "histogram",
                    "x": vals,
                    "name": run.name,
                    "opacity": 0.6,
                    "nbinsx": config.histogram_bins,
                }
            )
        layout = {
            "barmode": "overlay",
            "xaxis": {"title": {"text": xlabel}},
            "yaxis": {"title": {"text": "episodes"}},
            "margin": {"t": 30, "l": 50, "r": 10, "b": 45},
            "height": 300,
            "legend": {"orientation": "h"},
        }
        return div, title, {"data": data, "layout": layout}

    figs = [
        hist(lambda r: round(_spl(r), 4), "SPL", "SPL", "plot-spl"),
        hist(lambda r: r.get("steps"), "Steps", "steps", "plot-steps"),
        hist(
            lambda r: None if _path_ratio(r) is None else round(_path_ratio(r), 3),  # type: ignore[arg-type]
            "Path-length ratio (executed / shortest)",
            "path length / shortest path",
            "plot-ratio",
        ),
    ]
    breakdowns = [_step_breakdown(run.records) for run in runs]
    step_data = [
        {
            "type": "bar",
            "name": phase,
            "x": [run.name for run in runs],
            "y": [round(b.get(phase, 0.0), 2) for b in breakdowns],
        }
        for phase in STEP_PHASES
    ]
    figs.append(
        (
            "plot-step-time",
            "Step time (mean of per-episode medians, ms)",
            {
                "data": step_data,
                "layout": {
                    "barmode": "stack",
                    "yaxis": {"title": {"text": "ms / step"}},
                    "height": 300,
                    "margin": {"t": 30, "l": 50, "r": 10, "b": 45},
                },
            },
        )
    )
    return figs


def _script_json(data: Any) -> str:
    """JSON safe inside a <script> element: no ``<``, ``>`` or ``&`` at all (escaped as
    ``\\u003c`` ...), so neither ``</script>`` nor ``<!--`` can end or hide the element."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


_CSS = """
body{font-family:system-ui,sans-serif;margin:1.2em;color:#222}
table.grid{border-collapse:collapse;font-size:13px;margin:.5em 0}
table.grid td,table.grid th{border:1px solid #ccc;padding:3px 6px;text-align:right}
table.grid th{background:#f1f1f1}
table.grid td:first-child{text-align:left}
.note{font-size:12px;color:#555;max-width:70em}
.plots{display:grid;grid-template-columns:repeat(auto-fit,minmax(420px,1fr));gap:10px}
#episodes th{cursor:pointer;user-select:none}
#episodes td.cmd{font-family:monospace;font-size:11px;text-align:left;white-space:nowrap}
#episodes td.txt{text-align:left}
.controls{margin:.5em 0;font-size:13px}
"""

_JS = r"""
(function(){
  function plots(){
    var figs=JSON.parse(document.getElementById('figures').textContent);
    figs.forEach(function(f){
      Plotly.newPlot(f.id,f.figure.data,f.figure.layout,{displaylogo:false,responsive:true,staticPlot:false});
    });
  }
  var table=JSON.parse(document.getElementById('episode-data').textContent);
  var cols=table.columns, rows=table.rows, sortCol=-1, sortDir=1;
  var tbody=document.querySelector('#episodes tbody');
  var filterText=document.getElementById('filter-text'),
      filterRun=document.getElementById('filter-run'),
      filterOutcome=document.getElementById('filter-outcome'),
      counter=document.getElementById('episode-count');
  function distinct(i){var s={};rows.forEach(function(r){s[r[i]]=1});return Object.keys(s).sort();}
  function fill(sel,vals){
    vals.forEach(function(v){
      var o=document.createElement('option');o.value=v;o.textContent=v;sel.appendChild(o);
    });
  }
  fill(filterRun,distinct(0)); fill(filterOutcome,distinct(4));
  var LINK=cols.indexOf('replay'), CMD=cols.indexOf('command');
  function cell(tr,v,i){
    var td=document.createElement('td');
    if(i===LINK){
      if(v){var a=document.createElement('a');a.href=v;a.textContent='replay.png';td.appendChild(a);}
    }
    else if(i===CMD){td.className='cmd';td.textContent=v;}
    else {td.textContent=(v===null?'–':String(v)); if(typeof v==='string') td.className='txt';}
    tr.appendChild(td);
  }
  function render(){
    var q=filterText.value.toLowerCase(), run=filterRun.value, oc=filterOutcome.value;
    var shown=rows.filter(function(r){
      if(run && r[0]!==run) return false;
      if(oc && r[4]!==oc) return false;
      if(q){
        for(var i=0;i<r.length;i++){
          if(i!==CMD && r[i]!==null && String(r[i]).toLowerCase().indexOf(q)>=0) return true;
        }
        return false;
      }
      return true;
    });
    if(sortCol>=0){
      shown.sort(function(a,b){
        var x=a[sortCol], y=b[sortCol];
        if(x===y) return 0; if(x===null) return 1; if(y===null) return -1;
        if(typeof x==='number' && typeof y==='number') return sortDir*(x-y);
        return sortDir*String(x).localeCompare(String(y),undefined,{numeric:true});
      });
    }
    var frag=document.createDocumentFragment();
    shown.forEach(function(r){
      var tr=document.createElement('tr');r.forEach(function(v,i){cell(tr,v,i)});frag.appendChild(tr);
    });
    tbody.innerHTML=''; tbody.appendChild(frag);
    counter.textContent=shown.length+' of '+rows.length+' episodes';
  }
  document.querySelectorAll('#episodes th').forEach(function(th,i){
    th.addEventListener('click',function(){
      sortDir=(sortCol===i)?-sortDir:1; sortCol=i;
      document.querySelectorAll('#episodes th').forEach(function(h){h.removeAttribute('data-sort')});
      th.setAttribute('data-sort',sortDir>0?'asc':'desc');
      render();
    });
  });
  [filterText,filterRun,filterOutcome].forEach(function(el){el.addEventListener('input',render);});
  render();
  plots();
})();
"""


def build_report(folders: Sequence[Path], out: Path, config: ReportConfig = ReportConfig()) -> str:
    """The HTML page over the evaluation ``folders`` (the first is the comparison baseline);
    relative replay links assume the page is written to ``out``."""
    from plotly.offline import get_plotlyjs

    if not folders:
        raise ValueError("a report needs at least one evaluation folder")
    names: Counter[str] = Counter()
    runs = []
    for f in folders:
        base = Path(f).resolve().name or str(f)
        names[base] += 1
        runs.append(load_run(Path(f), base if names[base] == 1 else f"{base} ({names[base]})"))
    out_dir = Path(out).resolve().parent
    figs = _figures(runs, config)
    fig_json = _script_json([{"id": d, "figure": fig} for d, _, fig in figs])
    table_json = _script_json({"columns": EPISODE_COLUMNS, "rows": _episode_rows(runs, out_dir, config)})
    plot_divs = "".join(f"<div><h3>{_e(t)}</h3><div id='{d}' class='plot'></div></div>" for d, t, _ in figs)
    header = "".join(f"<th>{_e(c)}</th>" for c in EPISODE_COLUMNS)
    generated = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    sources = ", ".join(f"{_e(r.name)} = {_e(r.folder)}" for r in runs)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{_e(config.title)}</title>
<link rel="icon" href="data:,"><style>{_CSS}</style>
<script>{get_plotlyjs()}</script></head>
<body><h1>{_e(config.title)}</h1>
<p class="note">Generated {generated} by <code>r2f report</code> from {sources}.</p>
{_runs_section(runs, config)}
{_category_section(runs, config)}
{_comparison_section(runs, config)}
<h2>Distributions</h2><div class="plots">{plot_divs}</div>
<h2>Episodes</h2>
<div class="controls">filter <input id="filter-text" type="search" placeholder="text in any column">
run <select id="filter-run"><option value="">all</option></select>
outcome <select id="filter-outcome"><option value="">all</option></select>
<span id="episode-count"></span></div>
<p class="note">Click a column header to sort (again to reverse). A replay link appears when
<code>DIR/{REPLAY_DIR}/&lt;episode&gt;/replay.png</code> exists; the command on each row writes it.</p>
<table class="grid" id="episodes"><thead><tr>{header}</tr></thead><tbody></tbody></table>
<script type="application/json" id="figures">{fig_json}</script>
<script type="application/json" id="episode-data">{table_json}</script>
<script>{_JS}</script>
</body></html>
"""


def write_report(folders: Sequence[Path], out: Path, config: ReportConfig = ReportConfig()) -> Path:
    """Write :func:`build_report` to ``out`` (folders created); returns ``out``."""
    out = Path(out)
    page = build_report(folders, out, config)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
    log.info("wrote %s (%.1f MB)", out, out.stat().st_size / 1e6)
    return out
