// Trend chart of one dimension over time: values coloured pass/fail, the nominal, and the
// tolerance band filled between the limits (uPlot: fast canvas charts, 50 kB).
import uPlot from '../vendor/uPlot.esm.js';
import { COLORS } from './overlay.js';
import { limitsOf } from './ui.js';

export function trendChart(host, t, name) {
  const pts = [...t.points].sort((a, b) => new Date(a.created_at) - new Date(b.created_at));
  const xs = pts.map((p) => new Date(p.created_at).getTime() / 1000);
  const lim = limitsOf(t);
  const lo = lim ? lim[0] : null;
  const hi = lim ? lim[1] : null;
  const ok = pts.map((p) => (p.pass === false ? null : p.value));
  const bad = pts.map((p) => (p.pass === false ? p.value : null));
  const constant = (v) => xs.map(() => v);
  const width = Math.max(320, host.clientWidth || 800);
  const data = [xs, constant(hi), constant(lo), constant(t.nominal), ok, bad];
  const vals = pts.map((p) => p.value).filter((v) => v !== null);
  const all = [...vals, lo, hi].filter((v) => v !== null && v !== undefined);
  const span = all.length ? Math.max(...all) - Math.min(...all) : 1;
  const pad = span > 0 ? span * 0.15 : 0.01;
  const opts = {
    title: `${name}: trend`,
    width,
    height: 320,
    scales: { x: { time: true, range: (u, mn, mx) => { const p = Math.max(1, (mx - mn) * 0.04); return [mn - p, mx + p]; } }, y: { range: () => (all.length ? [Math.min(...all) - pad, Math.max(...all) + pad] : [0, 1]) } },
    series: [
      {},
      { label: 'upper limit', stroke: COLORS.fail, dash: [6, 4], width: 1, points: { show: false } },
      { label: 'lower limit', stroke: COLORS.fail, dash: [6, 4], width: 1, points: { show: false } },
      { label: 'nominal', stroke: '#8892a0', width: 1, points: { show: false } },
      { label: 'in tolerance', stroke: 'rgba(0,0,0,0)', width: 0, points: { show: true, size: 7, fill: COLORS.pass, stroke: COLORS.pass } },
      { label: 'out of tolerance', stroke: 'rgba(0,0,0,0)', width: 0, points: { show: true, size: 8, fill: COLORS.fail, stroke: COLORS.fail } },
    ],
    bands: lo !== null && hi !== null ? [{ series: [1, 2], fill: 'rgba(31,191,91,0.12)' }] : [],
    axes: [{ stroke: '#c9d1d9', grid: { stroke: '#2a2f37' } }, { stroke: '#c9d1d9', grid: { stroke: '#2a2f37' }, size: 70 }],
  };
  return new uPlot(opts, data, host);
}
