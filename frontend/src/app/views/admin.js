// Admin view: API keys (create: the key is shown once; revoke) and the audit log.
import { api, query } from '../api.js';
import { h, clear, field, errorBox, fmtTime, banner } from '../ui.js';

const ROLES = ['operator', 'qa', 'mes', 'admin'];

export async function render(root, segs, params, session) {
  const keysHost = h('div', { 'data-testid': 'keys' });
  const auditHost = h('div', { 'data-testid': 'audit' });
  const name = h('input', { type: 'text', required: true, placeholder: 'e.g. line-3 operator', 'data-testid': 'key-name' });
  const role = h('select', { 'data-testid': 'key-role' }, ROLES.map((r) => h('option', { value: r }, r)));
  const shown = h('div');
  const form = h('form.card', {
    onsubmit: async (e) => {
      e.preventDefault();
      clear(shown);
      try {
        const k = await api('/keys', { json: { name: name.value.trim(), role: role.value } });
        const keyEl = h('code.mono', { 'data-testid': 'new-key' }, k.key);
        clear(shown, h('div.newkey', h('b', `Key for ${k.name} (${k.role}): `), keyEl,
          h('button', { type: 'button', onclick: () => navigator.clipboard && navigator.clipboard.writeText(k.key).then(() => banner('Copied.', 'info')) }, 'Copy'),
          h('p.muted', 'It is shown only this once: the server keeps only a hash. Hand it over now.')));
        name.value = '';
        loadKeys();
        loadAudit();
      } catch (err) { clear(shown, errorBox(err, 'No key made')); }
    },
  }, h('h3', 'New API key'), h('div.row', field('Name', name), field('Role', role), h('button.primary', { type: 'submit', 'data-testid': 'create-key' }, 'Create')), shown);

  async function loadKeys() {
    try {
      const ks = (await api('/keys')).items || [];
      clear(keysHost, h('table.grid', { 'data-testid': 'keys-table' },
        h('thead', h('tr', ['name', 'role', 'starts with', 'created', 'by', ''].map((x) => h('th', x)))),
        h('tbody', ks.map((k) => h('tr', { 'data-id': k.id, 'data-name': k.name },
          h('td', k.name), h('td', k.role), h('td.mono', `${k.prefix}…`), h('td', fmtTime(k.created_at)), h('td', k.created_by || '—'),
          h('td', h('button.bad', {
            type: 'button',
            onclick: async () => {
              if (!confirm(`Revoke the key of ${k.name}? Whoever uses it is locked out at once.`)) return;
              try { await api(`/keys/${encodeURIComponent(k.id)}`, { method: 'DELETE' }); loadKeys(); loadAudit(); } catch (err) { banner(err.message); }
            },
          }, 'Revoke')))))));
    } catch (err) { clear(keysHost, errorBox(err, 'Keys could not be loaded')); }
  }

  async function loadAudit() {
    try {
      const a = (await api(`/audit${query({ limit: 50 })}`)).items || [];
      clear(auditHost, h('table.grid', { 'data-testid': 'audit-table' },
        h('thead', h('tr', ['at', 'who', 'role', 'action', 'object', 'details'].map((x) => h('th', x)))),
        h('tbody', a.map((e) => h('tr', h('td', fmtTime(e.at)), h('td', e.actor), h('td', e.actor_role || '—'), h('td', e.action),
          h('td.mono', `${e.object_type}${e.object_id ? ` ${String(e.object_id).slice(0, 8)}` : ''}`),
          h('td.mono.small', e.details ? JSON.stringify(e.details) : ''))))));
    } catch (err) { clear(auditHost, errorBox(err, 'Audit log could not be loaded')); }
  }

  clear(root, h('div.two-col', h('div', form, h('h2', 'API keys'), keysHost), h('div', h('h2', 'Audit log (newest first)'), auditHost)));
  await Promise.all([loadKeys(), loadAudit()]);
  return null;
}
