// The page: the maze editor, the options, and a plan's answer (path, metrics,
// x̂₀ per step, best-of-K candidates).  Only talks to the service (api.js).

import * as api from "./api.js";
import { Grid } from "./grid.js";
import { Player } from "./player.js";
import { cellAt, context, drawFrame, drawMaze, routeCells, starred } from "./render.js";

const SIZE = 480; // CSS px of the maze and x̂₀ canvases (fixed: nothing moves while a plan plays)
const THUMB = 108; // CSS px of a candidate
const $ = (id) => document.getElementById(id);
const canvas = $("maze");

const state = {
  grid: Grid.empty(16, 16),
  cursor: [0, 0],
  maxSide: 48, // replaced by the largest maze side served (/models max_side) once it answers
  source: null, // {png: File} while the maze on screen is an uploaded PNG's, until it is edited
  shown: null, // {body, query, source} of the plan on screen
  stroke: null, // the mode a pointer drag draws
  version: 0, // counts changes of the maze, so an answer for an older maze is not shown on a newer one
};

const mazeCtx = context(canvas, SIZE);
const trajCtx = context($("trajectory"), SIZE);
const player = new Player({
  button: $("play"), slider: $("frame"), label: $("frame-label"),
  draw: (frame) => drawFrame(trajCtx, state.grid, SIZE, frame),
});

// --- the maze -------------------------------------------------------------------

function redraw() {
  const body = state.shown?.body;
  const overlay = body ? { cells: starred(body.path_mask), route: routeCells(body.path, state.grid.width) } : {};
  drawMaze(mazeCtx, state.grid, SIZE, overlay, document.activeElement === canvas ? state.cursor : null);
  const cell = (c) => (c ? `row ${c[0]}, col ${c[1]}` : "none");
  $("endpoints").textContent = `${state.grid.height}×${state.grid.width}; start ${cell(state.grid.start)}; `
    + `goal ${cell(state.grid.goal)}; cursor ${cell(state.cursor)}.`;
}

// A new maze on screen (drawn empty, random, or read from an uploaded PNG's answer).
function setGrid(grid, sourceText) {
  state.version++;
  state.grid = grid;
  state.cursor = [0, 0];
  $("height").value = grid.height;
  $("width").value = grid.width;
  $("maze-source").textContent = sourceText;
  clearPlan();
}

// The user changed a cell: the plan on screen no longer belongs to this maze.
function edited() {
  state.version++;
  state.source = null;
  $("maze-source").textContent = "";
  clearPlan();
}

function draw(mode, [r, c]) {
  state.cursor = [r, c];
  state.grid.apply(mode, r, c);
  edited();
}

const currentMode = () => document.querySelector("input[name=mode]:checked").value;
const toggleWall = ([r, c]) => (state.grid.isWall(r, c) ? "free" : "wall");

canvas.addEventListener("pointerdown", (event) => {
  const cell = cellAt(state.grid, canvas, SIZE, event);
  if (!cell) return;
  canvas.focus();
  canvas.setPointerCapture(event.pointerId);
  const mode = currentMode();
  state.stroke = mode === "wall" ? toggleWall(cell) : mode; // a drag from a wall erases walls
  draw(state.stroke, cell);
});
canvas.addEventListener("pointermove", (event) => {
  if (!["wall", "free", "erase"].includes(state.stroke)) return; // start and goal are one cell
  const cell = cellAt(state.grid, canvas, SIZE, event);
  if (cell && (cell[0] !== state.cursor[0] || cell[1] !== state.cursor[1])) draw(state.stroke, cell);
});
for (const type of ["pointerup", "pointercancel"]) canvas.addEventListener(type, () => { state.stroke = null; });

const MOVES = { ArrowUp: [-1, 0], ArrowDown: [1, 0], ArrowLeft: [0, -1], ArrowRight: [0, 1] };
const KEYS = { w: "toggle", e: "erase", s: "start", g: "goal", Delete: "erase", Backspace: "erase" };
canvas.addEventListener("keydown", (event) => {
  if (event.ctrlKey || event.metaKey || event.altKey) return;
  const key = event.key.length === 1 ? event.key.toLowerCase() : event.key;
  if (key in MOVES) {
    const [dr, dc] = MOVES[key];
    const [r, c] = state.cursor;
    state.cursor = [Math.min(Math.max(r + dr, 0), state.grid.height - 1),
      Math.min(Math.max(c + dc, 0), state.grid.width - 1)];
    redraw();
  } else if (key in KEYS || key === " " || key === "Enter") {
    let mode = KEYS[key] ?? currentMode();
    if (mode === "toggle" || mode === "wall") mode = toggleWall(state.cursor);
    draw(mode, state.cursor);
  } else {
    return;
  }
  event.preventDefault(); // no page scroll on arrows and space
});
canvas.addEventListener("focus", redraw);
canvas.addEventListener("blur", redraw);

// Height and width from the inputs, or null with a message next to the bad one.
function sides() {
  const values = [];
  for (const name of ["height", "width"]) {
    const text = $(name).value.trim();
    const v = Number(text);
    if (!Number.isInteger(v) || v < 1 || v > state.maxSide) {
      showError(`${name}: must be a whole number in 1..${state.maxSide}, got ${text || "nothing"}`, name);
      return null;
    }
    values.push(v);
  }
  return values;
}

$("new-grid").addEventListener("click", () => {
  clearErrors();
  const hw = sides();
  if (hw) setGrid(Grid.empty(...hw), "");
});

async function randomMaze(family) {
  clearErrors();
  const seed = randomSeed();
  try {
    const answer = await api.randomMaze(family, $("height").value.trim(), $("width").value.trim(), seed);
    state.source = null;
    setGrid(Grid.fromWalls(answer.maze), `A ${family} maze, seed ${seed}.`);
  } catch (err) {
    report(err);
  }
}

$("upload").addEventListener("change", () => {
  const file = $("upload").files[0];
  if (!file) return;
  $("upload").value = ""; // so that choosing the same file again plans it again
  state.source = { png: file };
  plan();
});

// --- planning -------------------------------------------------------------------

const randomSeed = () => Math.floor(Math.random() * 2 ** 31);

// The options as query parameters; the seed is drawn here when none is given, so the
// page always knows it exactly (a JSON number past 2^53 would not survive JSON.parse).
function optionsQuery() {
  const query = new URLSearchParams({ model: $("model").value, return_trajectory: "true", return_candidates: "true" });
  for (const name of ["steps", "samples"]) {
    const text = $(name).value.trim();
    if (text !== "") query.set(name, text);
  }
  query.set("seed", $("seed").value.trim() || String(randomSeed()));
  return query;
}

let busy = false;

async function plan() {
  if (busy) return;
  const source = state.source ?? { rows: state.grid.rows() };
  const query = optionsQuery();
  const version = state.version;
  clearErrors();
  busy = true;
  $("plan").setAttribute("aria-busy", "true");
  $("status").textContent = "Planning…";
  try {
    const body = await api.plan(source, query);
    if (state.version !== version) {
      $("status").textContent = "The maze changed while planning: plan again.";
      return;
    }
    if (source.png) setGrid(Grid.fromRows(body.path_mask), `From ${source.png.name}.`);
    show(body, query, source);
    $("status").textContent = `Planned with ${body.model}.`;
  } catch (err) {
    if (source.png) state.source = null; // the editor's maze stays; the PNG's error shows by the upload
    $("status").textContent = "";
    report(err, source.png ? "upload" : null);
  } finally {
    busy = false;
    $("plan").removeAttribute("aria-busy");
  }
}

$("plan").addEventListener("click", plan);

$("download").addEventListener("click", async () => {
  const { query, source } = state.shown;
  clearErrors();
  try {
    const png = await api.plan(source, query, "image/png");
    const link = document.createElement("a");
    link.href = URL.createObjectURL(png);
    link.download = `plan-${query.get("model")}-seed${query.get("seed")}.png`;
    link.click();
    setTimeout(() => URL.revokeObjectURL(link.href), 10_000);
  } catch (err) {
    report(err, source.png ? "upload" : null);
  }
});

// --- the answer -----------------------------------------------------------------

const fmt = (v, digits) => (v === null ? "—" : typeof v === "boolean" ? (v ? "yes" : "no")
  : digits === undefined ? String(v) : v.toFixed(digits));

function show(body, query, source) {
  state.shown = { body, query, source };
  const t = body.timing_ms;
  const values = {
    model: `${body.model} · ${body.sampler}`, steps: fmt(body.steps), seed: query.get("seed"),
    valid_samples: `${body.valid_samples} of ${body.samples}`, reachable: fmt(body.reachable),
    canvas: `${body.canvas}×${body.canvas}`, validity: fmt(body.validity),
    single_path: fmt(body.single_path), branch_rate: fmt(body.branch_rate, 3),
    length_ratio: fmt(body.length_ratio, 3), path_length: fmt(body.path_length),
    shortest_length: fmt(body.shortest_length),
    queue: `${t.queue.toFixed(1)} ms`, compute: `${t.compute.toFixed(1)} ms`, total: `${t.total.toFixed(1)} ms`,
  };
  for (const [name, text] of Object.entries(values)) $(`m-${name}`).textContent = text;
  showCandidates(body);
  player.load(body.trajectory);
  $("download").disabled = false;
  redraw();
}

function clearPlan() {
  state.shown = null;
  for (const cell of document.querySelectorAll("td[id^=m-]")) cell.textContent = "—";
  showCandidates(null);
  player.clear();
  trajCtx.clearRect(0, 0, SIZE, SIZE);
  $("download").disabled = true;
  redraw();
}

function showCandidates(body) {
  const box = $("candidates");
  if (!body || body.candidates.length < 2) { // one sample: the answer is the candidate
    const hint = document.createElement("p");
    hint.className = "hint";
    hint.textContent = "With samples > 1, every candidate shows here; the chosen one is framed.";
    box.replaceChildren(hint);
    return;
  }
  box.replaceChildren(...body.candidates.map((cand, i) => {
    const figure = document.createElement("figure");
    figure.className = i === body.chosen ? "candidate chosen" : "candidate";
    const thumb = document.createElement("canvas");
    // a candidate's answer has no route: its path cells in the route's colour, visible when small
    drawMaze(context(thumb, THUMB), state.grid, THUMB, { route: starred(cand.path_mask) });
    const verdict = cand.single_path ? "single path" : cand.validity ? "valid" : "invalid";
    const moves = cand.path_length === null ? "" : `, ${cand.path_length} moves`;
    const caption = document.createElement("figcaption");
    caption.textContent = `#${i + 1}${i === body.chosen ? " chosen" : ""}: ${verdict}${moves}`;
    thumb.setAttribute("role", "img");
    thumb.setAttribute("aria-label", `candidate ${caption.textContent}`);
    figure.append(thumb, caption);
    return figure;
  }));
}

// --- errors ---------------------------------------------------------------------

// A refusal of the service, shown next to the field it names; anything else is a bug here.
function report(err, scope = null) {
  if (!(err instanceof api.ApiError)) throw err;
  showError(err.message, err.field, scope);
}

// The message goes next to the field (data-error-for in index.html); for an uploaded
// PNG (scope "upload"), maze errors go next to the upload.
function showError(message, field, scope = null) {
  const named = (attr) => field && document.querySelector(`[${attr}~="${CSS.escape(field)}"]`);
  const slot = (scope === "upload" && named("data-upload-error-for")) || named("data-error-for") || $("err-general");
  slot.textContent = message;
  for (const input of document.querySelectorAll(`[aria-describedby~="${slot.id}"]`)) {
    input.setAttribute("aria-invalid", "true");
  }
}

function clearErrors() {
  for (const slot of document.querySelectorAll(".error")) slot.textContent = "";
  for (const input of document.querySelectorAll("[aria-invalid]")) input.removeAttribute("aria-invalid");
}

// --- start ----------------------------------------------------------------------

async function start() {
  redraw();
  try {
    const [listed, names] = await Promise.all([api.models(), api.families()]);
    fillModels(listed.models, listed.max_side);
    $("families").replaceChildren(...names.map((name) => {
      const button = document.createElement("button");
      button.type = "button";
      button.textContent = name;
      button.setAttribute("aria-label", `Random ${name} maze`);
      button.addEventListener("click", () => randomMaze(name));
      return button;
    }));
  } catch (err) {
    report(err);
  }
}

function fillModels(cards, maxSide) {
  if (!cards.length) {
    showError("The service has no models loaded: planning will fail until it has.", null);
    return;
  }
  const grid = Math.max(...cards.map((card) => card.grid_size));
  state.maxSide = maxSide ?? grid;
  for (const name of ["height", "width"]) $(name).max = state.maxSide;
  const n = state.maxSide;
  $("max-side").textContent = n > grid
    ? `Sides 1 to ${n}: the largest model plans ${grid}×${grid}, larger mazes run on it at their own size.`
    : `Sides 1 to ${n}: the largest model plans ${n}×${n}.`;
  const kinds = [...new Set(cards.filter((card) => card.default).map((card) => card.kind))];
  const byKind = kinds.map((kind) => new Option(`${kind} (smallest that fits)`, kind));
  const group = document.createElement("optgroup");
  group.label = "By name";
  group.append(...cards.map((card) => new Option(`${card.name} (${card.grid_size}×${card.grid_size})`, card.name)));
  $("model").replaceChildren(...byKind, group);
  $("model").value = kinds.includes("flow") ? "flow" : cards[0].name;
}

start();
