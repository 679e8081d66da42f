// One measurement shown in full: verdict, image with overlay, dimensions, features.
// Used by the operator view (fresh result) and by the QA record detail.
import { api, blobUrl } from './api.js';
import { h, clear, fmtTol, num, fmtPoint, fmtTime, shortId, limitsOf, toleranceState, stateLabel, chip, errorBox, banner } from './ui.js';
import { t, tEnum, tReason, displayUnit, fmtNumber, fmtLength, pointSep } from './i18n.js';
import { OverlayViewer } from './viewer.js';
import { measurementItems, COLORS } from './overlay.js';
import { missingFields } from './contract.js';

function verdictCounts(rec) {
  const dims = rec.dimensions || [];
  const n = (st) => dims.filter((d) => toleranceState(d) === st).length;
  const sub = [];
  if (n('fail')) sub.push(t('verdict.out', { n: n('fail') }));
  if (n('indeterminate')) sub.push(t('verdict.indet', { n: n('indeterminate') }));
  if (n('missing')) sub.push(t('verdict.missing', { n: n('missing') }));
  if (n('near')) sub.push(t('verdict.near', { n: n('near') }));
  return sub;
}

/** The verdict of a record, big: pass / fail / indeterminate / incomplete / none / failed,
 * with the server's `verdict_reasons` when it sends them. `compact`: no reasons list. */
export function verdictBlock(rec, { compact = false } = {}) {
  if (rec.status === 'failed') {
    return h('div.verdict.v-failed', { 'data-testid': 'verdict', 'data-verdict': 'failed' },
      h('div.v-big', t('verdict.failed')), h('div.v-sub', rec.error ? (rec.error.message || String(rec.error)) : t('verdict.noReason')));
  }
  const v = rec.verdict;
  const dims = rec.dimensions || [];
  const sub = verdictCounts(rec);
  const reasons = Array.isArray(rec.verdict_reasons) ? rec.verdict_reasons.filter(Boolean).map(tReason) : [];
  const reasonList = reasons.length && !compact ? h('ul.v-reasons', { 'data-testid': 'verdict-reasons' }, reasons.map((r) => h('li', r))) : null;
  const known = { pass: 'v-pass', fail: 'v-fail', indeterminate: 'v-indeterminate', incomplete: 'v-incomplete' };
  if (known[v]) {
    // the reasons are listed below; the line under the headline repeats them only in the
    // compact block, which has no list
    const text = sub.join(' · ') || (v === 'pass' ? t('verdict.allIn', { n: dims.length }) : (reasonList ? '' : reasons.join(' · ')));
    return h(`div.verdict.${known[v]}`, { 'data-testid': 'verdict', 'data-verdict': v },
      h('div.v-big', t(`verdict.${v}`)), h('div.v-text', h('div.v-sub', text), reasonList));
  }
  return h('div.verdict.v-none', { 'data-testid': 'verdict', 'data-verdict': 'none' }, h('div.v-big', t('verdict.none')), h('div.v-sub', t('verdict.noProgram', { n: dims.length })));
}

function metaList(rec) {
  const tm = rec.timings_ms || {};
  const total = tm.total ?? Object.values(tm).reduce((a, b) => a + (typeof b === 'number' ? b : 0), 0);
  const by = rec.operator || rec.created_by || null;
  const src = (s) => tEnum('source', s);
  // [data-key (stable, English), label key, value]
  const rows = [
    ['record', 'meta.record', rec.id],
    ['measured', 'meta.measured', fmtTime(rec.created_at)],
    ['by', 'meta.by', by ? (typeof by === 'object' ? `${by.name || ''} (${tEnum('role', by.role)})` : by) : '—'],
    ['part', 'meta.part', rec.part_id ? h('a', { href: `#/parts/${encodeURIComponent(rec.part_id)}`, 'data-part-id': rec.part_id }, shortId(rec.part_id), rec.part_version ? ` v${rec.part_version}` : '') : t('meta.none')],
    ['serial', 'meta.serial', rec.serial_number || '—'],
    ['station', 'meta.station', rec.station || '—'],
    ['calibration', 'meta.calibration', rec.calibration_id ? h('a', { href: `#/calibration/${rec.calibration_id}` }, shortId(rec.calibration_id)) : (rec.units === 'px' ? t('meta.nonePixels') : '—')],
    ['units', 'meta.units', rec.units || '—'],
    ['thickness', 'meta.thickness', rec.thickness_mm !== null && rec.thickness_mm !== undefined ? `${fmtLength(rec.thickness_mm, 'mm')} (${rec.thickness_source ? src(rec.thickness_source) : '?'})` : `— (${rec.thickness_source ? src(rec.thickness_source) : t('meta.none')})`],
    ['image', 'meta.image', rec.image_size ? `${rec.image_size[0]} × ${rec.image_size[1]} px` : '—'],
    ...(rec.capture ? [['captured', 'meta.captured', t(rec.capture.spot ? 'meta.capturedSpot' : 'meta.capturedLine', {
      station: rec.capture.station || '', source: rec.capture.thickness_source ? src(rec.capture.thickness_source) : '?',
      spot: rec.capture.spot ? fmtPoint(rec.capture.spot.center_px, 'px') : '' })]] : []),
    ['edge method', 'meta.method', rec.method ? `${tEnum('method', rec.method)}${rec.threshold_level !== undefined ? ` (Tc ${num(rec.threshold_level, 1)})` : ''}` : '—'],
    ['pipeline', 'meta.pipeline', total ? `${num(total, 0)} ms` : '—'],
  ];
  return h('dl.meta', { 'data-testid': 'meta' }, rows.flatMap(([k, label, v]) => [h('dt', t(label)), h('dd', { 'data-key': k }, v)]));
}

function layerToggles(viewer, counts) {
  const row = (layer, label, color) => {
    const cb = h('input', { type: 'checkbox', checked: true, 'data-layer': layer, onchange: () => viewer.setLayerVisible(layer, cb.checked) });
    return h('label.layer', cb, h('span.swatch', { style: { background: color } }), `${label} (${counts[layer] || 0})`);
  };
  return h('div.layers', { 'data-testid': 'layers' },
    row('upper', t('layer.upper'), COLORS.upper), row('lower', t('layer.lower'), COLORS.lower),
    row('features', t('layer.features'), COLORS.fit), row('dimensions', t('layer.dimensions'), COLORS.pass),
    h('div.legend', ['pass', 'near', 'fail'].map((s) => h('span.legend-item', h('span.swatch', { style: { background: COLORS[s] } }), stateLabel(s))),
      dimFilter(viewer, counts.dimensions || 0)),
  );
}

// With many dimensions (the automatic set of a big part has dozens) the image gets busy:
// show all of them, only those failing or near a limit, or none.
function dimFilter(viewer, n) {
  const sel = h('select.small', { 'data-testid': 'dim-filter', title: t('layer.filterTitle') },
    h('option', { value: 'all' }, t('layer.all')), h('option', { value: 'attention' }, t('layer.attention')));
  const apply = () => viewer.setFilter(sel.value === 'attention' ? (it) => it.layer !== 'dimensions' || it.state === 'fail' || it.state === 'near' || it.state === 'missing' : null);
  sel.addEventListener('change', apply);
  if (n > 25) { sel.value = 'attention'; apply(); }
  return sel;
}

export function dimensionTable(rec, onPick) {
  const du = displayUnit(rec.units || 'mm');
  const dg = du.digits;
  const L = (v) => (v === null || v === undefined ? null : v * du.scale);
  const dims = rec.dimensions || [];
  if (!dims.length) return h('p.muted', t('dims.none'));
  const body = dims.map((d, i) => {
    const st = toleranceState(d);
    const lim = limitsOf(d);
    const dev = d.deviation !== undefined && d.deviation !== null ? d.deviation
      : d.nominal !== null && d.nominal !== undefined && d.value !== null && d.value !== undefined ? d.value - d.nominal : null;
    const U = d.U ?? (d.u !== undefined && d.u !== null ? 2 * d.u : d.uncertainty !== undefined && d.uncertainty !== null ? 2 * d.uncertainty : null);
    const scaled = { tol_lower: L(d.tol_lower), tol_upper: L(d.tol_upper) };
    return h(`tr.dim.row-${st}`, { 'data-testid': 'dim-row', 'data-name': d.name, 'data-state': st, onclick: () => onPick && onPick(i, d), title: t('dims.clickHint') },
      h('td.name', { title: [d.name, d.kind, d.fit && d.fit.toUpperCase()].filter(Boolean).join(' · ') }, d.name, d.fit ? h('span.muted', ` (${d.fit.toUpperCase()})`) : null),
      h('td.num', { 'data-testid': 'dim-value' }, num(L(d.value), dg)),
      h('td.num', num(L(d.nominal), dg)),
      h('td.num.nowrap', lim ? fmtTol(scaled, dg) : '—'),
      h('td.num', dev === null ? '—' : `${dev >= 0 ? '+' : '−'}${fmtNumber(Math.abs(L(dev)), dg)}`),
      h('td.num', { 'data-testid': 'dim-U' }, U === null ? '—' : `±${fmtNumber(L(U), dg)}`),
      h('td', chip(st)));
  });
  return h('table.grid.dims', { 'data-testid': 'dimensions' },
    h('thead', h('tr', [t('dims.dimension'), t('dims.value', { unit: du.unit }), t('dims.nominal'), t('dims.tol'), t('dims.dev'), t('dims.U'), t('dims.state')].map((x) => h('th', x)))),
    h('tbody', body));
}

// a point of a record in the display unit (mm or inch), without the unit (it heads the column)
function fmtPointIn(p, units) {
  return p ? `(${fmtLength(p[0], units, { unit: false })}${pointSep()}${fmtLength(p[1], units, { unit: false })})` : '—';
}

function featureTables(rec) {
  const units = rec.units || 'mm';
  const du = displayUnit(units);
  const L = (v) => fmtLength(v, units, { unit: false });
  const L4 = (v) => fmtLength(v, units, { unit: false, extraDigits: 1 });
  const f = rec.features || {};
  const circ = [...(f.circles || []).map((c) => ({ ...c, _k: 'circle' })), ...(f.arcs || []).map((c) => ({ ...c, _k: 'arc' }))];
  return h('details.features',
    h('summary', t('feat.summary', { c: (f.circles || []).length, a: (f.arcs || []).length, l: (f.lines || []).length })),
    circ.length ? h('table.grid', h('thead', h('tr', [t('feat.id'), t('feat.kind'), `⌀ (${du.unit})`, t('feat.centre', { unit: du.unit }), t('feat.roundness', { unit: du.unit }), 'n'].map((x) => h('th', x)))),
      h('tbody', circ.map((c) => h('tr', { 'data-feature': c.id }, h('td', c.id), h('td', t(`feat.${c._k}`)), h('td.num', L(c.diameter)), h('td.num', fmtPointIn(c.center, units)), h('td.num', L4(c.roundness)), h('td.num', c.n_points))))) : null,
    (f.lines || []).length ? h('table.grid', h('thead', h('tr', [t('feat.id'), t('feat.from', { unit: du.unit }), t('feat.to', { unit: du.unit }), t('feat.straightness', { unit: du.unit }), 'n'].map((x) => h('th', x)))),
      h('tbody', f.lines.map((l) => h('tr', { 'data-feature': l.id }, h('td', l.id), h('td.num', fmtPointIn(l.p1, units)), h('td.num', fmtPointIn(l.p2, units)), h('td.num', L4(l.straightness)), h('td.num', l.n_points))))) : null,
  );
}

/** An alert naming the drawn fields the record lacks (see contract.js), or null. */
export function contractAlert(rec) {
  const missing = missingFields(rec);
  if (!missing.length) return null;
  const shown = missing.slice(0, 8).join(', ') + (missing.length > 8 ? `, ${t('contract.more', { n: missing.length })}` : '');
  return h('div.error', { role: 'alert', 'data-testid': 'contract-error', 'data-missing': missing.join(' ') },
    t('contract.missing', { fields: shown }));
}

/**
 * Render a finished (or failed) measurement into `container`.
 * Returns {viewer, destroy}.
 */
export async function renderMeasurement(container, rec, { extra, top } = {}) {
  clear(container);
  const viewerHost = h('div.viewer-host');
  const side = h('aside.side');
  container.append(verdictBlock(rec), ...[contractAlert(rec)].filter(Boolean), h('div.result-grid', viewerHost, side));
  if (top) side.append(top); // e.g. the QA review: first thing in the detail
  if (rec.status === 'failed') {
    side.append(metaList(rec));
    clear(viewerHost, h('div.viewer-empty', t('rec.noResult')));
    return { viewer: null, destroy() {} };
  }
  const viewer = new OverlayViewer(viewerHost);
  window.sgViewer = viewer; // for the browser tests and for debugging from the console
  const { items, dimIds } = measurementItems(rec);
  const counts = {};
  for (const it of items) if (it.type !== 'markers') counts[it.layer] = (counts[it.layer] || 0) + 1;
  viewer.setItems(items);
  const table = dimensionTable(rec, (i, d) => {
    const id = dimIds.get(i);
    for (const tr of table.querySelectorAll('tr.dim')) tr.classList.remove('picked');
    const tr = table.querySelectorAll('tr.dim')[i];
    if (tr) tr.classList.add('picked');
    if (!id || !viewer.focus(id)) banner(t('rec.noGeometry', { name: d.name }), 'info');
  });
  const warnings = (rec.warnings || []).map((w) => (typeof w === 'string' ? w : w.message || JSON.stringify(w)));
  if (warnings.length) side.append(h('div.warnings', { 'data-testid': 'warnings' }, h('b', t('rec.warnings')), h('ul', warnings.map((w) => h('li', w)))));
  side.append(layerToggles(viewer, counts), h('h3', t('rec.dimensions')), table, featureTables(rec), h('h3', t('rec.record')), metaList(rec));
  if (extra) side.append(extra);
  const partLink = side.querySelector('a[data-part-id]');
  if (partLink) api(`/parts/${encodeURIComponent(rec.part_id)}`).then((p) => { partLink.firstChild.textContent = p.name; }).catch(() => {});
  try {
    const url = await blobUrl(`/measurements/${encodeURIComponent(rec.id)}/image`);
    await viewer.open(url);
  } catch (err) {
    viewerHost.prepend(errorBox(err, t('rec.imageFailed')));
  }
  return { viewer, destroy() { viewer.destroy(); if (window.sgViewer === viewer) window.sgViewer = null; } };
}

export function progressBlock() {
  const bar = h('div.bar-fill');
  const text = h('span.progress-text', t('progress.uploading'));
  const el = h('div.progress', { 'data-testid': 'progress' }, h('div.bar', bar), text);
  return {
    el,
    update(rec, elapsedMs) {
      const p = typeof rec.progress === 'number' ? rec.progress : null;
      el.dataset.status = rec.status;
      bar.classList.toggle('indeterminate', p === null && rec.status !== 'done' && rec.status !== 'failed');
      bar.style.width = p !== null ? `${Math.round(100 * Math.min(1, Math.max(0, p)))}%` : rec.status === 'done' ? '100%' : '';
      const stage = rec.stage ? ` · ${tEnum('stage', rec.stage)}` : '';
      text.textContent = `${tEnum('status', rec.status)}${stage} · ${fmtNumber(elapsedMs / 1000, 1)} s`;
    },
    uploading(file) { el.dataset.status = 'uploading'; bar.classList.add('indeterminate'); text.textContent = file ? t('progress.uploadingFile', { name: file.name }) : t('progress.uploading'); },
  };
}

function decisionChip(decision) {
  return chip(decision === 'accepted' ? 'pass' : 'fail', t(decision === 'accepted' ? 'qa.accepted' : 'qa.rejected'));
}

/** The QA review: the current decision, its history (`reviews`, newest first), and the
 * Accept/Reject buttons, which are disabled once decided: a change of decision is its own,
 * explicit action ("Change the decision…"), with a comment. */
export function reviewPanel(rec, canReview, onDone) {
  const box = h('div.review.card', { 'data-testid': 'review' }, h('h3', t('qa.review')));
  const history = Array.isArray(rec.reviews) && rec.reviews.length ? [...rec.reviews] : (rec.review ? [rec.review] : []);
  history.sort((a, b) => String(b.at || '').localeCompare(String(a.at || '')));
  const current = rec.review || history[0] || null;
  if (current) {
    box.append(h('p', { 'data-testid': 'review-state' }, decisionChip(current.decision), ' ', t('qa.by', { decision: '', by: current.by || '?', at: fmtTime(current.at) }).trim()),
      current.comment ? h('blockquote', current.comment) : null);
  } else box.append(h('p.muted', { 'data-testid': 'review-state' }, t('qa.notReviewed')));
  if (history.length > 1 || (history.length === 1 && Array.isArray(rec.reviews))) {
    box.append(h('details.review-history', { 'data-testid': 'review-history', open: history.length > 1 },
      h('summary', `${t('qa.history')} (${history.length})`),
      h('ol', history.map((r) => h('li', { 'data-testid': 'review-history-item' }, decisionChip(r.decision), ' ', `${r.by || '?'} · ${fmtTime(r.at)}`, r.comment ? h('span.muted', ` — ${r.comment}`) : null)))));
  }
  if (!canReview || rec.status !== 'done') return box;
  const comment = h('textarea', { rows: 2, placeholder: t('qa.comment'), 'data-testid': 'review-comment' });
  const msg = h('div');
  const send = async (decision, btn) => {
    btn.disabled = true;
    clear(msg);
    try {
      const out = await api(`/measurements/${encodeURIComponent(rec.id)}/review`, { json: { decision, comment: comment.value } });
      onDone(out);
    } catch (err) { clear(msg, errorBox(err)); btn.disabled = false; }
  };
  const decided = !!current;
  const acc = h('button.ok.big', { type: 'button', 'data-testid': 'accept', disabled: decided, onclick: () => send('accepted', acc) }, t('qa.accept'));
  const rej = h('button.bad.big', { type: 'button', 'data-testid': 'reject', disabled: decided, onclick: () => send('rejected', rej) }, t('qa.reject'));
  box.append(comment, h('div.row', acc, rej), msg);
  if (decided) {
    const other = current.decision === 'accepted' ? 'rejected' : 'accepted';
    comment.hidden = true;
    const change = h('button', { type: 'button', 'data-testid': 'change-decision' }, t('qa.change'));
    const confirmBtn = h('button', { type: 'button', class: other === 'accepted' ? 'ok' : 'bad', 'data-testid': 'confirm-change', hidden: true },
      t('qa.changeTo', { decision: t(other === 'accepted' ? 'qa.accepted' : 'qa.rejected') }));
    change.addEventListener('click', () => { comment.hidden = false; confirmBtn.hidden = false; change.hidden = true; comment.focus(); });
    confirmBtn.addEventListener('click', () => {
      if (!comment.value.trim()) { clear(msg, errorBox(t('qa.commentNeeded'))); comment.focus(); return; }
      send(other, confirmBtn);
    });
    box.append(h('div.row', change, confirmBtn));
  }
  return box;
}
