// Test-only: decodes a file of raw MAVLink bytes with node-mavlink (an independent
// implementation) and prints one JSON line per packet whose CRC (with CRC_EXTRA) checks,
// then a summary line. Arrays come out as name_0, name_1, ...; 64-bit integers as
// strings of digits (exact); NaN as null. Used by tests/unit/test_mavlink_node.cpp and
// tests/e2e/test_clients_e2e.cpp.
'use strict';
const fs = require('fs');
const { PassThrough } = require('stream');
const { createMavLinkStream, minimal, common } = require('node-mavlink');

const REGISTRY = { ...minimal.REGISTRY, ...common.REGISTRY };
const path = process.argv[2];
if (!path) {
  console.error('usage: node decode_mavlink.cjs FILE');
  process.exit(2);
}

let packets = 0;
let crcErrors = 0;
let unknown = 0;
const input = new PassThrough();
const reader = createMavLinkStream(input, { onCrcError: () => { crcErrors++; } });
const out = [];
reader.on('data', (packet) => {
  const clazz = REGISTRY[packet.header.msgid];
  if (!clazz) {
    unknown++;
    return;
  }
  const data = packet.protocol.data(packet.payload, clazz);
  const fields = {};
  const put = (name, v) => { fields[name] = typeof v === 'bigint' ? v.toString() : v; };
  for (const f of clazz.FIELDS) {
    const v = data[f.name];
    if (Array.isArray(v)) v.forEach((x, i) => put(`${f.source}_${i}`, x));
    else put(f.source, v);
  }
  packets++;
  out.push(JSON.stringify({
    magic: packet.header.magic,
    msgid: packet.header.msgid,
    seq: packet.header.seq,
    sysid: packet.header.sysid,
    compid: packet.header.compid,
    len: packet.header.payloadLength,
    fields,
  }));
  if (out.length >= 1000) process.stdout.write(out.splice(0).join('\n') + '\n');
});
reader.on('end', () => {
  if (out.length) process.stdout.write(out.join('\n') + '\n');
  process.stdout.write(JSON.stringify({ summary: true, packets, crc_errors: crcErrors, unknown }) + '\n');
});
input.end(fs.readFileSync(path));
