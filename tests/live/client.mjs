// Foxglove WebSocket test client of heli_bringup live_view, on @foxglove/ws-protocol's FoxgloveClient.
//
//   node client.mjs main '{"url": "ws://127.0.0.1:8765", ...}'   channels, CDR data, scene, parameters, services
//   node client.mjs bad  '{"url": ...}'                          bad clients beside a good one
//   node client.mjs watch '{"url": ..., "topics": [...]}'         subscribe and count (bench/bench_live_view.py)
//   node client.mjs hostile '{"url": ..., "big": [n, ...]}'       start-up / unknown parameters, n-entry requests (issue 21)
//   node client.mjs subprotocols '{"url": ..., "offers": [[...]]}' each subprotocol name, an oversized message (issue 21)
//
// Prints one JSON object per line ({"event": ...}); the pytest wrapper
// (tests/test_heli_bringup_live_view.py) compares them with what rclpy sees. Exit 0 when the
// scenario ran to its end ({"event": "done"}), 1 with {"event": "fail", "reason": ...} otherwise.
import net from "node:net";
import crypto from "node:crypto";

import WebSocket from "ws";
import wsProtocol from "@foxglove/ws-protocol";
import { parse } from "@foxglove/rosmsg";
import { MessageReader, MessageWriter } from "@foxglove/rosmsg2-serialization";

const { FoxgloveClient } = wsProtocol;
// foxglove-sdk servers speak the protocol under this subprotocol name (FoxgloveClient's own
// constant is the older "foxglove.websocket.v1"; the messages are the same; live_view serves both)
const SUBPROTOCOL = "foxglove.sdk.v1";
const [mode, cfgText] = process.argv.slice(2);
const cfg = JSON.parse(cfgText ?? "{}");
const TIMEOUT_MS = (cfg.timeout_s ?? 60) * 1000;

const emit = (event, fields = {}) => process.stdout.write(JSON.stringify({ event, ...fields }) + "\n");
const fail = (reason) => {
  emit("fail", { reason });
  process.exit(1);
};
setTimeout(() => fail(`scenario not finished in ${TIMEOUT_MS / 1000} s`), TIMEOUT_MS).unref();

/** Resolve when pred() is true, checked on every event of the client (and every 20 ms). */
function until(pred, what, ms = TIMEOUT_MS) {
  return new Promise((resolve, reject) => {
    const t0 = Date.now();
    const tick = () => {
      let v;
      try {
        v = pred();
      } catch (e) {
        reject(e);
        return;
      }
      if (v) resolve(v);
      else if (Date.now() - t0 > ms) reject(new Error(`timed out waiting for ${what}`));
      else setTimeout(tick, 20);
    };
    tick();
  });
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const stampNs = (t) => BigInt(t.sec) * 1000000000n + BigInt(t.nanosec ?? t.nsec);

/** A connected FoxgloveClient with everything it received kept in `s`. */
async function connect(url, protocols = [SUBPROTOCOL]) {
  const ws = new WebSocket(url, protocols);
  const client = new FoxgloveClient({ ws });
  const s = { ws, client, info: null, channels: new Map(), services: new Map(), readers: new Map(), subs: new Map(),
    msgs: [], params: [], statuses: [], responses: new Map(), failures: new Map(), errors: [], closed: false };
  client.on("serverInfo", (i) => (s.info = i));
  client.on("advertise", (chs) => chs.forEach((c) => s.channels.set(c.topic, c)));
  client.on("advertiseServices", (svcs) => svcs.forEach((v) => s.services.set(v.name, v)));
  client.on("unadvertiseServices", (ids) => ids.forEach((id) => [...s.services].forEach(([n, v]) => v.id === id && s.services.delete(n))));
  client.on("parameterValues", (p) => s.params.push(p));
  client.on("status", (m) => s.statuses.push(m));
  client.on("message", (m) => s.msgs.push(m));
  client.on("serviceCallResponse", (r) => s.responses.set(r.callId, r));
  client.on("serviceCallFailure", (r) => s.failures.set(r.callId, r));
  client.on("error", (e) => s.errors.push(String(e?.message ?? e)));
  client.on("close", () => (s.closed = true));
  await until(() => s.info, `serverInfo from ${url}`, 20000);
  return s;
}

/** Subscribe a topic; messages of it are decoded with its advertised ros2msg schema (or JSON). */
function subscribe(s, topic) {
  const ch = s.channels.get(topic);
  if (!ch) throw new Error(`no channel ${topic}`);
  if (ch.encoding === "cdr") s.readers.set(ch.id, new MessageReader(parse(ch.schema, { ros2: true })));
  const id = s.client.subscribe(ch.id);
  s.subs.set(id, ch);
  return id;
}

function decode(s, m) {
  const ch = s.subs.get(m.subscriptionId);
  const bytes = new Uint8Array(m.data.buffer, m.data.byteOffset, m.data.byteLength);
  const msg = ch.encoding === "cdr" ? s.readers.get(ch.id).readMessage(bytes) : JSON.parse(Buffer.from(bytes).toString("utf8"));
  return { topic: ch.topic, msg, logTime: m.timestamp };
}

// quaternion helpers (x, y, z, w) for the transform chain
const qmul = (a, b) => ({
  w: a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
  x: a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
  y: a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
  z: a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
});
const rotate = (q, v) => {
  const p = qmul(qmul(q, { w: 0, x: v[0], y: v[1], z: v[2] }), { w: q.w, x: -q.x, y: -q.y, z: -q.z });
  return [p.x, p.y, p.z];
};
/** Rotation of `child` in `root` from a foxglove.FrameTransforms message. */
function chain(tf, child, root = "rig") {
  const by = new Map(tf.transforms.map((t) => [t.child_frame_id, t]));
  let q = { w: 1, x: 0, y: 0, z: 0 };
  for (let f = child; f !== root; f = by.get(f).parent_frame_id) q = qmul(by.get(f).rotation, q);
  return q;
}

async function getParam(s, name, id) {
  s.client.getParameters([name], id);
  const r = await until(() => s.params.find((p) => p.id === id), `parameterValues ${id}`);
  return r.parameters.find((p) => p.name === name);
}

async function callService(s, name, callId) {
  const svc = await until(() => s.services.get(name), `service ${name} advertised`);
  const writer = new MessageWriter(parse(svc.request.schema, { ros2: true }));
  s.client.sendServiceCallRequest({ serviceId: svc.id, callId, encoding: svc.request.encoding, data: writer.writeMessage({}) });
  await until(() => s.responses.get(callId) || s.failures.get(callId), `response to ${name}`);
  if (s.failures.get(callId)) throw new Error(`${name} failed: ${s.failures.get(callId).message}`);
  const r = s.responses.get(callId);
  const reader = new MessageReader(parse(svc.response.schema, { ros2: true }));
  return { type: svc.type, response: reader.readMessage(new Uint8Array(r.data.buffer, r.data.byteOffset, r.data.byteLength)) };
}

// ------------------------------------------------------------------------------------- main
async function main() {
  const s = await connect(cfg.url);
  emit("server", { name: s.info.name, capabilities: s.info.capabilities, encodings: s.info.supportedEncodings });
  const want = cfg.topics;
  await until(() => want.every((t) => s.channels.has(t)), `channels ${want}`, 20000);
  emit("channels", { channels: [...s.channels.values()].map((c) => ({ topic: c.topic, encoding: c.encoding,
    schemaName: c.schemaName, schemaEncoding: c.schemaEncoding, schema: c.schema })) });
  for (const c of s.channels.values()) if (c.encoding === "cdr") parse(c.schema, { ros2: true }); // every schema parses

  // data: the attitude (CDR) and the scene's transforms (JSON), decoded here
  for (const t of ["/heli/attitude", "/heli/actuator_cmd", "/diagnostics", "/live_view/tf", "/live_view/scene", "/live_view/rpy_deg"]) {
    subscribe(s, t);
  }
  let att = 0, tfs = 0, rpys = 0, other = 0, scene = null;
  let seen = 0;
  await until(() => {
    for (; seen < s.msgs.length; seen++) {
      const { topic, msg, logTime } = decode(s, s.msgs[seen]);
      if (topic === "/heli/attitude") {
        att++;
        emit("attitude", { stamp: String(stampNs(msg.header.stamp)), log_time: String(logTime), frame_id: msg.header.frame_id,
          q: [msg.quaternion.x, msg.quaternion.y, msg.quaternion.z, msg.quaternion.w] });
      } else if (topic === "/live_view/tf") {
        tfs++;
        const body = chain(msg, "heli_body");
        emit("tf", { stamp: String(stampNs(msg.transforms[0].timestamp)), body_x: rotate(body, [1, 0, 0]),
          frames: msg.transforms.map((t) => t.child_frame_id) });
      } else if (topic === "/live_view/rpy_deg") {
        rpys++;
        emit("rpy", { stamp: String(stampNs(msg.header.stamp)), estimate: msg.estimate, truth: msg.truth ?? null,
          reference: msg.reference ?? null });
      } else if (topic === "/live_view/scene") {
        scene = msg.entities.map((e) => ({ id: e.id, frame_id: e.frame_id }));
      } else other++;
    }
    return att >= cfg.n_attitude && tfs >= cfg.n_tf && rpys >= cfg.n_tf && scene?.some((e) => e.id === "ground_truth_ghost") && other > 0;
  }, `${cfg.n_attitude} attitudes, ${cfg.n_tf} transforms, the scene`);
  emit("scene", { entities: scene, other_messages: other });
  for (const id of [...s.subs.keys()]) s.client.unsubscribe(id);

  // parameters: read, set, rejected, updates (own set and an external one)
  const name = "/heli/pid.roll.p";
  const p0 = await getParam(s, name, "get1");
  emit("param_get", { value: p0.value, type: p0.type ?? null });
  s.client.subscribeParameterUpdates([name]);
  s.client.setParameters([{ name, value: cfg.roll_p_new, type: "float64" }], "set1");
  const r1 = await until(() => s.params.find((p) => p.id === "set1"), "set1 answer");
  emit("param_set", { value: r1.parameters.find((p) => p.name === name)?.value });
  await until(() => s.params.some((p) => p.id === undefined && p.parameters.some((q) => q.name === name && q.value === cfg.roll_p_new)),
    "parameter update after the set");
  const nStatus = s.statuses.length;
  s.client.setParameters([{ name, value: cfg.roll_p_bad, type: "float64" }], "set2");
  const r2 = await until(() => s.params.find((p) => p.id === "set2"), "set2 answer");
  const st = await until(() => s.statuses.slice(nStatus).find((m) => m.message.includes(name)), "rejection status");
  emit("param_rejected", { value: r2.parameters.find((p) => p.name === name)?.value, status: st.message, level: st.level });
  emit("await_external", { value: cfg.roll_p_external });
  await until(() => s.params.some((p) => p.id === undefined && p.parameters.some((q) => q.name === name && q.value === cfg.roll_p_external)),
    "parameter update of an external set", 30000);
  emit("external_update", { value: cfg.roll_p_external });

  // services: std_srvs/Trigger ~/reset of pid_node
  const r = await callService(s, "/heli/pid/reset", 1);
  emit("service", { name: "/heli/pid/reset", type: r.type, success: r.response.success, message: r.response.message,
    services: [...s.services.keys()].sort() });
  if (s.errors.length) emit("client_errors", { errors: s.errors.slice(0, 5) });
  s.client.close();
  emit("done");
}

// ------------------------------------------------------------------------------------- bad clients
/** A raw TCP client that completes the WebSocket handshake, then sends half a frame and vanishes. */
function disconnectMidMessage(url) {
  const u = new URL(url);
  return new Promise((resolve, reject) => {
    const sock = net.connect(Number(u.port), u.hostname);
    const key = crypto.randomBytes(16).toString("base64");
    let buf = "";
    sock.on("error", reject);
    sock.on("connect", () => sock.write(`GET / HTTP/1.1\r\nHost: ${u.host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n` +
      `Sec-WebSocket-Key: ${key}\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: ${SUBPROTOCOL}\r\n\r\n`));
    sock.on("data", (d) => {
      buf += d.toString("latin1");
      if (!buf.includes("\r\n\r\n")) return;
      if (!buf.startsWith("HTTP/1.1 101")) return reject(new Error(`handshake refused: ${buf.split("\r\n")[0]}`));
      // a masked text frame announcing 1000 bytes, of which 10 are sent
      const head = Buffer.from([0x81, 0xfe, 0x03, 0xe8, 1, 2, 3, 4]);
      sock.write(Buffer.concat([head, Buffer.from('{"op":"sub')]), () => {
        sock.destroy();
        resolve();
      });
    });
  });
}

async function bad() {
  const good = await connect(cfg.url);
  await until(() => good.channels.has("/heli/attitude"), "attitude channel");
  subscribe(good, "/heli/attitude");
  await until(() => good.msgs.length >= 10, "10 attitudes on the good client");

  // 1. unknown channels, subscriptions, services; malformed and unknown requests
  const b = await connect(cfg.url);
  b.client.subscribe(987654);
  b.client.unsubscribe(4242);
  b.ws.send("{not json");
  b.ws.send("[]");
  b.ws.send('{"op":"no_such_op"}');
  b.ws.send('{"op":"subscribe"}');
  b.ws.send(new Uint8Array([0xff, 0x01, 0x02, 0x03]));
  b.client.sendServiceCallRequest({ serviceId: 31337, callId: 5, encoding: "cdr", data: new Uint8Array([0, 1, 0, 0]) });
  b.client.getParameters(["nonsense", "/heli/no_node.x"], "badget");
  b.client.setParameters([{ name: "/heli/no_node.x", value: 1 }], "badset");
  await sleep(500);
  emit("bad_requests", { statuses: b.statuses.length, sample: b.statuses.slice(0, 3).map((m) => m.message) });

  // 2. a flood of malformed messages with subscribe/unsubscribe churn: the server answers each
  // with an error status until this client's control queue is full, then drops the client
  const f = await connect(cfg.url);
  await until(() => f.channels.has("/heli/imu/data_raw"), "imu channel on the flooding client");
  const imu = f.channels.get("/heli/imu/data_raw").id;
  for (let k = 0; k < cfg.flood; k++) {
    f.ws.send(`{"op": "subscribe", "subscriptions": [{"id": ${k}, "channelId": ${imu}`); // cut short
    if (k % 20 === 0) f.client.unsubscribe(f.client.subscribe(imu));
  }
  const invalid = () => f.statuses.filter((m) => m.message.startsWith("Invalid message")).length;
  await until(() => f.closed || invalid() >= cfg.flood, "the flood answered or its client dropped", 30000);
  emit("flood", { sent: cfg.flood, invalid_statuses: invalid(), dropped: f.closed });
  f.ws.terminate();

  // 3. a flood of parameter requests: answered, beyond the bridge's rate with nothing
  const g = await connect(cfg.url);
  for (let k = 0; k < cfg.param_flood; k++) g.client.getParameters(["/heli/pid.roll.p"], `pflood${k}`);
  await until(() => g.params.filter((p) => p.id?.startsWith("pflood")).length >= cfg.param_flood, "every parameter request answered");
  const answers = g.params.filter((p) => p.id?.startsWith("pflood"));
  emit("param_flood", { sent: cfg.param_flood, answered: answers.length, with_value: answers.filter((p) => p.parameters.length > 0).length });
  g.ws.terminate();

  // 4. disconnect in the middle of a message
  await disconnectMidMessage(cfg.url);
  await disconnectMidMessage(cfg.url);
  b.ws.terminate();

  // the good client still gets data and parameters
  const n0 = good.msgs.length;
  await until(() => good.msgs.length >= n0 + 25, "25 more attitudes on the good client after the bad clients", 20000);
  await sleep(2000); // let the request bucket refill
  const p = await getParam(good, "/heli/pid.roll.p", "after");
  emit("good_client", { attitudes: good.msgs.length, new_attitudes: good.msgs.length - n0, roll_p: p?.value ?? null,
    closed: good.closed, errors: good.errors.slice(0, 3) });
  good.client.close();
  emit("done");
}

// ------------------------------------------------------------------------------------- hostile parameter requests
/** Connect, retrying until the server is up (a launch_rig run starts it). */
async function connectRetry(url, protocols = [SUBPROTOCOL]) {
  const t0 = Date.now();
  for (;;) {
    try {
      return await connect(url, protocols);
    } catch (e) {
      if (Date.now() - t0 > TIMEOUT_MS) throw new Error(`no server at ${url}: ${e}`);
      await sleep(200);
    }
  }
}

/** setParameters `params` (or the ready JSON text of one) as request `id`; the status that matches. */
async function setAndWatch(s, params, id, match, waitMs = 20000) {
  const n0 = s.statuses.length;
  const simNow = () => (s.msgs.length ? Number(stampNs(decode(s, s.msgs[s.msgs.length - 1]).msg.header.stamp)) / 1e9 : null);
  const sentAt = simNow(); // sim s of the latest attitude: when in the run the request went
  if (typeof params === "string") s.ws.send(params);
  else s.client.setParameters(params, id);
  const st = await until(() => s.closed || s.statuses.slice(n0).find((m) => m.message.includes(match)), `status "${match}"`, waitMs);
  return { status: st === true ? null : st.message, closed: s.closed, close: s.closeInfo ?? null, sent_sim_s: sentAt, answered_sim_s: simNow() };
}

// issue 21: start-up parameters, unknown names and a 200 000-entry request through the protocol
async function hostile() {
  // one message of n entries, all the harmless roll.p = value (the red team's 200 000: 9 MB),
  // built before the run (the JSON of 200 000 entries costs this process a second of CPU)
  const big = cfg.big.map((n) => [n, JSON.stringify({ op: "setParameters", id: `big${n}`,
    parameters: Array.from({ length: n }, () => ({ name: "/heli/pid.roll.p", value: cfg.big_value, type: "float64" })) })]);
  emit("built", { bytes: big.map(([, text]) => text.length) });
  let s = await connectRetry(cfg.url);
  s.ws.on("close", (code, reason) => (s.closeInfo = { code, reason: String(reason) }));
  await until(() => s.channels.has("/heli/attitude"), "attitude channel");
  subscribe(s, "/heli/attitude");
  await until(() => s.msgs.length >= 50, "50 attitudes: the loop runs"); // the requests come during the run
  const out = {};
  for (const node of ["/heli/pid", "/heli/cekf"]) {
    out[node] = await setAndWatch(s, [{ name: `${node}.use_sim_time`, value: false }], `sim${node}`, `${node}.use_sim_time`);
  }
  out.unknown = await setAndWatch(s, [{ name: "/heli/pid.no_such_gain", value: 1.0 }], "unknown", "no_such_gain");
  const p0 = await getParam(s, "/heli/pid.roll.p", "p0");
  for (const [n, text] of big) {
    await sleep(1500); // the entry bucket refills between the hostile requests
    out[`big${n}`] = { bytes: Buffer.byteLength(text), ...(await setAndWatch(s, text, `big${n}`, `${n} entries`, 60000)) };
    if (s.closed) s = await connectRetry(cfg.url); // refused by closing the connection: a new one still works
  }
  const p1 = await getParam(s, "/heli/pid.roll.p", "p1");
  out.roll_p = { before: p0?.value ?? null, after: p1?.value ?? null };
  emit("hostile", out);
  s.client.close();
  emit("done");
}

// ------------------------------------------------------------------------------------- subprotocols, message size
// issue 21 item 9: each subprotocol name offered alone (and both) gets the protocol, under the name
// it asked for; a message over the server's limit closes the connection with 1009 and its reason
async function subprotocols() {
  const out = {};
  for (const names of cfg.offers) {
    const s = await connectRetry(cfg.url, names);
    await until(() => s.channels.has("/heli/attitude"), `channels under ${names}`);
    let p = null; // a parameter of pid_node through the protocol (live_view finds the node within a discovery period)
    for (let k = 0; !p && k < 100; k++) p = (await getParam(s, "/heli/pid.roll.p", `get-${names}-${k}`)) ?? (await sleep(200), null);
    out[names.join(",")] = { protocol: s.ws.protocol, server: s.info.name, channels: s.channels.size, roll_p: p?.value ?? null };
    s.client.close();
  }
  const s = await connectRetry(cfg.url);
  let close = null;
  s.ws.on("close", (code, reason) => (close = { code, reason: String(reason) }));
  const pad = "x".repeat(cfg.oversize);
  s.ws.send(JSON.stringify({ op: "getParameters", parameterNames: ["/heli/pid.roll.p"], id: pad }));
  await until(() => close, "the close after an oversized message", 20000);
  out.oversize = { bytes: cfg.oversize, ...close, errors: s.errors.slice(0, 3) };
  const again = await connectRetry(cfg.url, [cfg.offers[0][0]]);
  out.after = { protocol: again.ws.protocol, server: again.info.name };
  again.client.close();
  emit("subprotocols", out);
  emit("done");
}

// ------------------------------------------------------------------------------------- watch (benchmarks)
/** Connect (retrying until the server is up), subscribe cfg.topics, count messages until SIGINT/SIGTERM. */
async function watch() {
  let s = null;
  const t0 = Date.now();
  while (!s) {
    try {
      s = await connect(cfg.url);
    } catch {
      if (Date.now() - t0 > TIMEOUT_MS) throw new Error(`no server at ${cfg.url}`);
      await sleep(200);
    }
  }
  await until(() => cfg.topics.every((t) => s.channels.has(t)), `channels ${cfg.topics}`, 30000);
  for (const t of cfg.topics) subscribe(s, t);
  emit("subscribed", { topics: cfg.topics });
  const count = new Map();
  let bytes = 0;
  s.client.on("message", (m) => {
    const t = s.subs.get(m.subscriptionId).topic;
    count.set(t, (count.get(t) ?? 0) + 1);
    bytes += m.data.byteLength;
  });
  const report = () => emit("counts", { seconds: (Date.now() - t0) / 1000, bytes, messages: Object.fromEntries(count), closed: s.closed });
  const stop = () => {
    report();
    process.exit(0);
  };
  process.on("SIGINT", stop);
  process.on("SIGTERM", stop);
  setInterval(report, 5000);
}

({ bad, watch, hostile, subprotocols }[mode] ?? main)().catch((e) => fail(String(e?.stack ?? e)));
