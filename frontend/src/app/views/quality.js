// Quality view: SPC of one dimension (individuals and moving-range charts with control
// limits and Nelson-rule flags, histogram with the tolerance band, Cp/Cpk and Pp/Ppk) per
// part-program version, and gauge studies (type-1, gauge R&R) built from tagged records.
import uPlot from '../../vendor/uPlot.esm.js';
import { api, query } from '../api.js';
import { h, clear, field, errorBox, num, chip, fmtTol, busy } from '../ui.js';
import { COLORS } from '../overlay.js';
import { t, tEnum, tReason, has, fmtSignificant, fmtPlain, fmtLength, displayUnit } from '../i18n.js';

function listOf(x) { return Array.isArray(x) ? x : (x && x.items) || []; }
// the x axis of the I and MR charts counts samples: whole numbers only
const AXES = (unit, whole = true) => [{ stroke: '#c9d1d9', grid: { stroke: '#2a2f37' }, values: ticks, ...(whole ? { incrs: [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000] } : {}) }, { stroke: '#c9d1d9', grid: { stroke: '#2a2f37' }, size: 72, values: ticks, label: unit || undefined }];
// SS and MS span many decades (mm² of a 0.01 mm process): 4 significant digits.
const sig = (v) => fmtSignificant(v, 4);
const idxState = (c) => (c === null || c === undefined ? 'none' : c >= 1.33 ? 'pass' : c >= 1.0 ? 'near' : 'fail');
const idxText = (c) => t(`cap.${idxState(c)}`);
// axis ticks in the user's locale (uPlot's own formatter follows the browser's language)
const ticks = (u, splits) => splits.map(fmtPlain);

function tabs(active) {
  return h('div.tabs',
    h('a', { href: '#/quality', class: active === 'spc' ? 'active' : '', 'data-testid': 'tab-spc' }, t('spc.tab')),
    h('a', { href: '#/quality/studies', class: active === 'studies' ? 'active' : '', 'data-testid': 'tab-studies' }, t('study.tab')));
}

export async function render(root, segs, params) {
  if (segs[0] === 'studies') return renderStudies(root, segs[1], params);
  return renderSpc(root, params);
}

// --- SPC --------------------------------------------------------------------------------
function lineChart(host, title, xs, series, width, unit) {
  const opts = {
    title, width, height: 240,
    scales: { x: { time: false }, y: { auto: true } },
    series: [{ label: t('spc.sample') }, ...series.map((s) => ({ value: (u, v) => (v === null || v === undefined ? '—' : fmtPlain(v)), ...s.opts }))],
    axes: AXES(unit),
    legend: { show: true },
  };
  return new uPlot(opts, [xs, ...series.map((s) => s.data)], host);
}

function spcCharts(host, s) {
  const width = Math.max(360, host.clientWidth || 900);
  // lengths in the display unit (mm or inch; px stays px)
  const du = displayUnit(s.unit);
  const S = (v) => (v === null || v === undefined ? null : v * du.scale);
  const xs = s.points.map((p) => p.index + 1);
  const vals = s.points.map((p) => S(p.value));
  const flagged = s.points.map((p) => (p.flags.length ? S(p.value) : null));
  const c = s.chart;
  const flat = (v) => xs.map(() => S(v));
  const lim = s.capability;
  const iSeries = [
    { opts: { label: t('spc.value'), stroke: '#7aa2f7', width: 1.5, points: { show: true, size: 5, fill: '#7aa2f7' } }, data: vals },
    { opts: { label: t('spc.ucl'), stroke: COLORS.fail, width: 1, dash: [6, 4], points: { show: false } }, data: flat(c.ucl) },
    { opts: { label: t('spc.centre'), stroke: '#8892a0', width: 1, points: { show: false } }, data: flat(c.center) },
    { opts: { label: t('spc.lcl'), stroke: COLORS.fail, width: 1, dash: [6, 4], points: { show: false } }, data: flat(c.lcl) },
    { opts: { label: t('spc.violated'), stroke: 'rgba(0,0,0,0)', width: 0, points: { show: true, size: 10, fill: COLORS.fail, stroke: COLORS.fail } }, data: flagged },
  ];
  if (lim.usl !== null) iSeries.push({ opts: { label: t('spc.usl'), stroke: '#e0af68', width: 1, dash: [2, 3], points: { show: false } }, data: flat(lim.usl) });
  if (lim.lsl !== null) iSeries.push({ opts: { label: t('spc.lsl'), stroke: '#e0af68', width: 1, dash: [2, 3], points: { show: false } }, data: flat(lim.lsl) });
  const iHost = h('div.chart-host', { 'data-testid': 'spc-i-chart' });
  const mrHost = h('div.chart-host', { 'data-testid': 'spc-mr-chart' });
  const histHost = h('div.chart-host', { 'data-testid': 'spc-histogram' });
  host.append(iHost, mrHost, histHost);
  const charts = [lineChart(iHost, t('spc.iTitle', { name: s.dimension, unit: du.unit }), xs, iSeries, width, du.unit)];
  charts.push(lineChart(mrHost, t('spc.mrTitle', { unit: du.unit }), xs, [
    { opts: { label: 'MR', stroke: '#9ece6a', width: 1.5, points: { show: true, size: 4 } }, data: s.points.map((p) => S(p.moving_range)) },
    { opts: { label: t('spc.ucl'), stroke: COLORS.fail, width: 1, dash: [6, 4], points: { show: false } }, data: flat(c.mr_ucl) },
    { opts: { label: 'MR̄', stroke: '#8892a0', width: 1, points: { show: false } }, data: flat(c.mr_center) },
  ], width, du.unit));
  const hg = { ...s.histogram, edges: s.histogram.edges.map(S) };
  const mids = hg.edges.slice(0, -1).map((e, i) => (e + hg.edges[i + 1]) / 2);
  const bw = hg.edges[1] - hg.edges[0];
  const bars = uPlot.paths.bars({ size: [0.95, Infinity], align: 0 });
  const histSeries = [{ label: t('spc.count'), stroke: '#7aa2f7', fill: 'rgba(122,162,247,0.45)', paths: bars, points: { show: false } }];
  const yMax = Math.max(1, ...hg.counts) * 1.15;
  const band = [];
  if (lim.lsl !== null && lim.usl !== null) {
    histSeries.push({ label: `${t('spc.lsl')} / ${t('spc.usl')}`, stroke: '#e0af68', width: 2, points: { show: false }, paths: () => null });
    band.push(S(lim.lsl), S(lim.usl));
  }
  const histOpts = {
    title: t('spc.histTitle', { unit: du.unit }), width, height: 220,
    scales: { x: { time: false, range: () => [Math.min(hg.edges[0], ...band) - bw, Math.max(hg.edges.at(-1), ...band) + bw] }, y: { range: () => [0, yMax] } },
    series: [{ label: t('spc.value'), value: (u, v) => (v === null || v === undefined ? '—' : fmtPlain(v)) }, ...histSeries],
    axes: [AXES(du.unit, false)[0], { ...AXES()[1], label: t('spc.count'), incrs: [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000] }],
    hooks: {
      draw: [(u) => {
        if (!band.length) return;
        const ctx = u.ctx;
        ctx.save();
        ctx.strokeStyle = '#e0af68'; ctx.lineWidth = 2; ctx.setLineDash([6, 4]);
        for (const v of band) {
          const x = u.valToPos(v, 'x', true);
          ctx.beginPath(); ctx.moveTo(x, u.bbox.top); ctx.lineTo(x, u.bbox.top + u.bbox.height); ctx.stroke();
        }
        ctx.restore();
      }],
    },
  };
  const histData = [mids, hg.counts];
  if (band.length) histData.push(mids.map(() => null));
  charts.push(new uPlot(histOpts, histData, histHost));
  return charts;
}

async function renderSpc(root, params) {
  const parts = listOf(await api('/parts').catch(() => []));
  const partSel = h('select', { 'data-testid': 'spc-part' }, h('option', { value: '' }, t('trend.choosePart')), parts.map((p) => h('option', { value: p.id }, p.name)));
  const dimSel = h('select', { 'data-testid': 'spc-dimension' });
  const verSel = h('select', { 'data-testid': 'spc-version' }, h('option', { value: '' }, t('spc.newest')));
  const msg = h('div');
  const stats = h('div.stats', { 'data-testid': 'spc-stats' });
  const rules = h('div', { 'data-testid': 'spc-rules' });
  const host = h('div');
  let charts = [];

  async function loadDims() {
    clear(dimSel);
    if (!partSel.value) return;
    try {
      const p = await api(`/parts/${encodeURIComponent(partSel.value)}`);
      const names = ((p.program || p).dimensions || []).map((d) => d.name);
      for (const n of names) dimSel.append(h('option', { value: n }, n));
      if (params.get('dimension') && names.includes(params.get('dimension'))) dimSel.value = params.get('dimension');
    } catch (err) { clear(msg, errorBox(err)); }
  }
  partSel.addEventListener('change', () => { clear(verSel, h('option', { value: '' }, t('spc.newest'))); loadDims(); });
  if (params.get('part_id')) partSel.value = params.get('part_id');
  await loadDims();

  async function draw() {
    clear(msg); clear(stats); clear(rules);
    for (const c of charts) c.destroy();
    charts = []; clear(host);
    if (!partSel.value || !dimSel.value) { clear(msg, errorBox(t('trend.chooseBoth'))); return; }
    try {
      const s = await api(`/spc${query({ part_id: partSel.value, dimension: dimSel.value, part_version: verSel.value })}`);
      const keep = verSel.value;
      clear(verSel, h('option', { value: '' }, t('spc.newest')), s.versions.filter((v) => v.part_version !== null)
        .map((v) => h('option', { value: String(v.part_version) }, t('spc.versionOption', { v: v.part_version, n: v.n }))));
      verSel.value = keep;
      const du = displayUnit(s.unit);
      const L = (v) => fmtLength(v, s.unit, { extraDigits: 1 });
      const scaledTol = { tol_lower: s.tol_lower === null || s.tol_lower === undefined ? null : s.tol_lower * du.scale, tol_upper: s.tol_upper === null || s.tol_upper === undefined ? null : s.tol_upper * du.scale };
      const cap = s.capability;
      clear(stats,
        h('div.stat', h('span', t('spc.version')), h('b', { 'data-testid': 'spc-shown-version' }, s.part_version === null ? '—' : `v${s.part_version}`)),
        h('div.stat', h('span', 'n'), h('b', { 'data-testid': 'spc-n' }, s.points.length)),
        h('div.stat', h('span', t('spc.leftOut')), h('b', s.excluded_rejected)),
        h('div.stat', h('span', t('trend.mean')), h('b', L(cap.mean))),
        h('div.stat', h('span', t('spc.sigmaWithin')), h('b', L(cap.sigma_within))),
        h('div.stat', h('span', t('spc.sigmaOverall')), h('b', L(cap.std_overall))),
        h('div.stat', h('span', t('trend.tolerance')), h('b', scaledTol.tol_lower === null ? '—' : `${fmtTol(scaledTol, du.digits)} ${du.unit}`)),
        ...[['Cp', cap.cp], ['Cpk', cap.cpk], ['Pp', cap.pp], ['Ppk', cap.ppk]].map(([k, v]) =>
          h('div.stat', h('span', k), h('b', { 'data-testid': `spc-${k.toLowerCase()}` }, num(v, 2)), chip(idxState(v), idxText(v)))));
      if (!s.chart) { clear(msg, h('p.muted', t('spc.needTwo'))); return; }
      clear(rules, s.rules_violated.length
        ? h('div.card', h('b', t('spc.rulesTitle')), h('ul', s.rules_violated.map((r) => h('li', t('spc.ruleLine', { rule: r.rule, text: has(`spc.rule.${r.rule}`) ? t(`spc.rule.${r.rule}`) : r.description, n: r.points })))))
        : h('p.muted', t('spc.noRule')));
      charts = spcCharts(host, s);
      history.replaceState(null, '', `#/quality?${new URLSearchParams({ part_id: partSel.value, dimension: dimSel.value })}`);
    } catch (err) { clear(msg, errorBox(err, t('spc.loadFailed'))); }
  }
  const form = h('form.card.filters', { onsubmit: (e) => { e.preventDefault(); draw(); } },
    field(t('hist.part'), partSel), field(t('trend.dimension'), dimSel), field(t('spc.programVersion'), verSel),
    h('div.row', h('button.primary', { type: 'submit', 'data-testid': 'show-spc' }, t('spc.show'))));
  clear(root, tabs('spc'), form, msg, stats, rules, host);
  if (partSel.value && dimSel.value) await draw();
  return () => { for (const c of charts) c.destroy(); };
}

// --- gauge studies -----------------------------------------------------------------------
function type1Table(r, unit) {
  const L = (v, extra = 1) => fmtLength(v, unit, { extraDigits: extra });
  return h('table.dims', { 'data-testid': 'study-result' },
    h('tbody',
      h('tr', h('th', t('study.repeats')), h('td', r.n)),
      h('tr', h('th', t('study.reference')), h('td', L(r.reference))),
      h('tr', h('th', t('trend.mean')), h('td', L(r.mean))),
      h('tr', h('th', t('study.bias')), h('td', `${L(r.bias)} (t = ${num(r.t_bias, 2)}, p = ${num(r.p_bias, 3)})`)),
      h('tr', h('th', 's'), h('td', L(r.std, 2))),
      h('tr', h('th', 'Cg'), h('td', { 'data-testid': 'study-cg' }, num(r.cg, 2), ' ', chip(idxState(r.cg), idxText(r.cg)))),
      h('tr', h('th', 'Cgk'), h('td', { 'data-testid': 'study-cgk' }, num(r.cgk, 2), ' ', chip(idxState(r.cgk), idxText(r.cgk)))),
      h('tr', h('th', t('study.minTol')), h('td', L(r.min_tolerance))),
      h('tr', h('th', t('study.verdict')), h('td', chip(r.capable ? 'pass' : 'fail', r.capable ? t('study.capable') : t('study.notCapable'))))));
}

function grrTables(r, unit) {
  // σ of the components in the display unit (mm or inch; px stays px)
  const du = displayUnit(unit);
  const anova = h('table.dims', { 'data-testid': 'study-anova' },
    h('thead', h('tr', [t('study.source'), t('study.df'), t('study.ss', { unit: du.unit }), t('study.ms', { unit: du.unit }), 'F', 'p'].map((x) => h('th', x)))),
    h('tbody', r.anova.map((row) => h('tr', h('td', tEnum('anova', row.source)), h('td', row.df), h('td', sig(row.ss === null || row.ss === undefined ? row.ss : row.ss * du.scale * du.scale)),
      h('td', sig(row.ms === null || row.ms === undefined ? row.ms : row.ms * du.scale * du.scale)), h('td', num(row.f, 2)), h('td', num(row.p, 4))))));
  const comp = ['ev', 'av', 'interaction', 'grr', 'pv'];
  const comps = h('table.dims', { 'data-testid': 'study-components' },
    h('thead', h('tr', [t('study.component'), `σ (${du.unit})`, t('study.pctTv'), t('study.pctContribution'), t('study.pctTol')].map((x) => h('th', x)))),
    h('tbody', comp.map((k) => h('tr', h('td', t(`study.comp.${k}`)), h('td', sig(r[k] === null || r[k] === undefined ? r[k] : r[k] * du.scale)), h('td', num(r.pct_tv[k], 1)),
      h('td', num(r.pct_contribution[k], 1)), h('td', r.pct_tolerance ? num(r.pct_tolerance[k], 1) : '—')))));
  const state = r.acceptance === 'acceptable' ? 'pass' : r.acceptance === 'marginal' ? 'near' : 'fail';
  return h('div', anova, comps,
    h('p', 'ndc ', h('b', { 'data-testid': 'study-ndc' }, r.ndc), ' · %GRR ', h('b', { 'data-testid': 'study-grr' }, `${num(r.pct_tv.grr, 1)} %`), ' ',
      chip(state, tEnum('acceptance', r.acceptance)), r.interaction_pooled ? h('span.muted', ` ${t('study.pooled')}`) : null));
}

async function renderStudyDetail(root, id) {
  const st = await api(`/studies/${encodeURIComponent(id)}`);
  const msg = h('div');
  const mid = h('input', { placeholder: t('study.midPh'), required: true, 'data-testid': 'entry-measurement' });
  const part = h('input', { value: '1', size: 4, 'data-testid': 'entry-part' });
  const appr = h('input', { value: 'A', size: 8, 'data-testid': 'entry-appraiser' });
  const trial = h('input', { type: 'number', min: 1, 'data-testid': 'entry-trial' });
  // the next trial of this part and appraiser (not the study's entry count)
  const nextTrial = () => {
    const same = st.entries.filter((e) => e.part_label === part.value.trim() && e.appraiser === appr.value.trim());
    trial.value = String(same.reduce((m, e) => Math.max(m, Number(e.trial) || 0), 0) + 1);
  };
  nextTrial();
  part.addEventListener('input', nextTrial);
  appr.addEventListener('input', nextTrial);
  const add = h('button.primary', { type: 'submit', 'data-testid': 'entry-add' }, t('study.addEntry'));
  const form = h('form.card.filters', {
    onsubmit: async (e) => {
      e.preventDefault();
      await busy(add, async () => {
        try {
          await api(`/studies/${encodeURIComponent(id)}/entries`, { method: 'POST', json: { measurement_id: mid.value.trim(), part_label: part.value.trim(), appraiser: appr.value.trim(), trial: Number(trial.value) } });
          await renderStudyDetail(root, id);
        } catch (err) { clear(msg, errorBox(err, t('study.notAdded'))); }
      });
    },
  }, field(t('study.measurement'), mid), field(t('study.part'), part), field(t('study.appraiser'), appr), field(t('study.trial'), trial), h('div.row', add));
  const result = st.result ? (st.kind === 'type1' ? type1Table(st.result, st.unit) : grrTables(st.result, st.unit))
    : h('p.muted', { 'data-testid': 'study-result-error' }, t('study.noResult', { reason: tReason(st.result_error) }));
  clear(root, tabs('studies'),
    h('div.card', h('h2', st.name), h('p.muted', has(`study.method.${st.kind}`) ? t(`study.method.${st.kind}`) : st.method),
      h('p', t('study.facts', { dim: st.dimension, n: st.entries.length }), st.tolerance ? ` · ${t('study.tolWidth', { tol: fmtLength(st.tolerance, st.unit || 'mm', { extraDigits: 1 }) })}` : '')),
    result, form, msg,
    h('details', h('summary', t('study.entries', { n: st.entries.length })),
      h('table.dims', h('thead', h('tr', ['#', t('study.part'), t('study.appraiser'), t('study.trial'), t('study.value', { unit: displayUnit(st.unit || 'mm').unit }), t('study.measurement')].map((x) => h('th', x)))),
        h('tbody', st.entries.map((e) => h('tr', h('td', e.id), h('td', e.part_label), h('td', e.appraiser), h('td', e.trial),
          h('td', fmtLength(e.value, st.unit || 'mm', { unit: false, extraDigits: 1 })), h('td', h('a', { href: `#/history/${e.measurement_id}` }, e.measurement_id.slice(0, 8)))))))));
}

async function renderStudies(root, id) {
  if (id) return renderStudyDetail(root, id);
  const studies = listOf(await api('/studies'));
  const msg = h('div');
  const name = h('input', { required: true, placeholder: t('study.namePh'), 'data-testid': 'study-name' });
  const kind = h('select', { 'data-testid': 'study-kind' }, h('option', { value: 'grr' }, t('study.kind.grr')), h('option', { value: 'type1' }, t('study.kind.type1')));
  const dim = h('input', { required: true, placeholder: t('study.dimPh'), 'data-testid': 'study-dimension' });
  const ref = h('input', { type: 'number', step: 'any', placeholder: t('study.refPh'), 'data-testid': 'study-reference' });
  const tol = h('input', { type: 'number', step: 'any', min: 0, placeholder: t('study.tolPh'), 'data-testid': 'study-tolerance' });
  const create = h('button.primary', { type: 'submit', 'data-testid': 'study-create' }, t('study.create'));
  const form = h('form.card.filters', {
    onsubmit: async (e) => {
      e.preventDefault();
      await busy(create, async () => {
        try {
          const body = { name: name.value.trim(), kind: kind.value, dimension: dim.value.trim() };
          if (ref.value !== '') body.reference_value = Number(ref.value);
          if (tol.value !== '') body.tolerance = Number(tol.value);
          const st = await api('/studies', { method: 'POST', json: body });
          location.hash = `#/quality/studies/${st.id}`;
        } catch (err) { clear(msg, errorBox(err, t('study.notCreated'))); }
      });
    },
  }, field(t('study.name'), name), field(t('study.kind'), kind), field(t('trend.dimension'), dim), field(t('study.refValue'), ref), field(t('study.tolWidthField'), tol), h('div.row', create));
  clear(root, tabs('studies'), form, msg,
    studies.length ? h('table.dims', { 'data-testid': 'study-list' },
      h('thead', h('tr', [t('study.study'), t('study.kind'), t('trend.dimension'), 'n', t('study.result')].map((x) => h('th', x)))),
      h('tbody', studies.map((s) => h('tr',
        h('td', h('a', { href: `#/quality/studies/${s.id}` }, s.name)), h('td', tEnum('study.kind', s.kind)), h('td', s.dimension), h('td', s.entries.length),
        h('td', s.result ? (s.kind === 'type1' ? `Cg ${num(s.result.cg, 2)} / Cgk ${num(s.result.cgk, 2)}` : `%GRR ${num(s.result.pct_tv.grr, 1)} % · ndc ${s.result.ndc}`) : h('span.muted', tReason(s.result_error)))))))
      : h('p.muted', t('study.none')));
}
