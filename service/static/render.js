// Drawing on canvases: the maze with a plan over it, one x̂₀ step, a candidate.
// A maze of any size is drawn centred in a fixed square, cell = floor(size / longest side),
// so the page never changes size when the maze or the plan does.

// The codec's PNG colours (genplanner/codec.py), so the page and a PNG answer agree.
export const COLOURS = {
  free: [255, 255, 255], wall: [0, 0, 0], start: [0, 200, 0], goal: [220, 0, 0],
  route: [40, 110, 255],  // the codec's path colour: the executable start->goal route
  cells: [170, 200, 255], // predicted path cells P off the route
};
const GAP = "#d8dce3";    // lines between free cells, when cells are large enough
const CURSOR = "#ff8c00";

export function layout(height, width, size) {
  const cell = Math.floor(size / Math.max(height, width));
  return { cell, x0: Math.floor((size - cell * width) / 2), y0: Math.floor((size - cell * height) / 2) };
}

// A canvas of size x size CSS px, its backing store at the screen's pixel ratio (sharp on HiDPI).
export function context(canvas, size) {
  const ratio = window.devicePixelRatio || 1;
  canvas.width = canvas.height = Math.round(size * ratio);
  canvas.style.width = canvas.style.height = `${size}px`;
  const ctx = canvas.getContext("2d");
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
  return ctx;
}

// The [row, col] under a pointer event, or null outside the maze.
export function cellAt(grid, canvas, size, event) {
  const box = canvas.getBoundingClientRect();
  const { cell, x0, y0 } = layout(grid.height, grid.width, size);
  const c = Math.floor((event.clientX - box.left - x0) / cell);
  const r = Math.floor((event.clientY - box.top - y0) / cell);
  return r >= 0 && r < grid.height && c >= 0 && c < grid.width ? [r, c] : null;
}

const css = ([r, g, b], a = 1) => `rgba(${r}, ${g}, ${b}, ${a})`;

// overlay: {cells, route}, Sets of cell indices r * width + c (either may be absent).
export function drawMaze(ctx, grid, size, overlay = {}, cursor = null) {
  const { cell, x0, y0 } = layout(grid.height, grid.width, size);
  const gap = cell >= 14 ? 1 : 0; // grid lines where they help drawing, not on dense 48x48 boards
  ctx.clearRect(0, 0, size, size);
  ctx.fillStyle = GAP;
  ctx.fillRect(x0, y0, cell * grid.width, cell * grid.height);
  for (let r = 0; r < grid.height; r++) {
    for (let c = 0; c < grid.width; c++) {
      const i = r * grid.width + c;
      const kind = grid.isStart(r, c) ? "start" : grid.isGoal(r, c) ? "goal" : grid.isWall(r, c) ? "wall"
        : overlay.route?.has(i) ? "route" : overlay.cells?.has(i) ? "cells" : "free";
      ctx.fillStyle = css(COLOURS[kind]);
      const inset = kind === "wall" ? 0 : gap;  // walls join up, free cells show the grid
      ctx.fillRect(x0 + c * cell, y0 + r * cell, cell - inset, cell - inset);
    }
  }
  if (cursor) {
    ctx.strokeStyle = CURSOR;
    ctx.lineWidth = 2;
    ctx.strokeRect(x0 + cursor[1] * cell + 1, y0 + cursor[0] * cell + 1, cell - 2, cell - 2);
  }
}

// One step of the trajectory: x̂₀ in [-1, 1] from white (-1) to the route's blue (+1).
export function drawFrame(ctx, grid, size, frame) {
  const { cell, x0, y0 } = layout(grid.height, grid.width, size);
  ctx.clearRect(0, 0, size, size);
  for (let r = 0; r < grid.height; r++) {
    for (let c = 0; c < grid.width; c++) {
      let colour;
      if (grid.isStart(r, c)) colour = COLOURS.start;
      else if (grid.isGoal(r, c)) colour = COLOURS.goal;
      else if (grid.isWall(r, c)) colour = [60, 60, 60];
      else {
        const a = (Math.max(-1, Math.min(1, frame[r][c])) + 1) / 2;
        colour = COLOURS.free.map((v, k) => Math.round(v + a * (COLOURS.route[k] - v)));
      }
      ctx.fillStyle = css(colour);
      ctx.fillRect(x0 + c * cell, y0 + r * cell, cell, cell);
    }
  }
}

// The cells of an answer's grid rows marked '*' (path cells P off start and goal).
export function starred(rows) {
  const cells = new Set();
  rows.forEach((row, r) => [...row].forEach((ch, c) => { if (ch === "*") cells.add(r * row.length + c); }));
  return cells;
}

// The cells of a route [[r, c], ...].
export function routeCells(route, width) {
  return new Set((route ?? []).map(([r, c]) => r * width + c));
}
