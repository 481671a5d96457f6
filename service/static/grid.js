// The maze being edited: H x W walls, a start and a goal (either may be
// missing while the user draws; POST /plan then says which one).
// Cells are [row, col], as in the API.

export class Grid {
  constructor(height, width) {
    this.height = height;
    this.width = width;
    this.walls = new Uint8Array(height * width);
    this.start = null;
    this.goal = null;
  }

  // An empty grid with the start top-left and the goal bottom-right.
  static empty(height, width) {
    const g = new Grid(height, width);
    if (height * width >= 2) {
      g.start = [0, 0];
      g.goal = [height - 1, width - 1];
    }
    return g;
  }

  // From the walls form of POST /plan's maze (GET /mazes/random answers it).
  static fromWalls({ walls, start, goal }) {
    const g = new Grid(walls.length, walls[0].length);
    walls.forEach((row, r) => row.forEach((v, c) => { g.walls[r * g.width + c] = v; }));
    g.start = [...start];
    g.goal = [...goal];
    return g;
  }

  // From grid rows ('#' wall, '.' or '*' free, 'S' start, 'G' goal): an answer's path_mask.
  static fromRows(rows) {
    const g = new Grid(rows.length, rows[0].length);
    rows.forEach((row, r) => [...row].forEach((ch, c) => {
      if (ch === "#") g.walls[r * g.width + c] = 1;
      else if (ch === "S") g.start = [r, c];
      else if (ch === "G") g.goal = [r, c];
    }));
    return g;
  }

  // The grid rows POST /plan reads.
  rows() {
    const out = [];
    for (let r = 0; r < this.height; r++) {
      let row = "";
      for (let c = 0; c < this.width; c++) {
        row += this.isStart(r, c) ? "S" : this.isGoal(r, c) ? "G" : this.isWall(r, c) ? "#" : ".";
      }
      out.push(row);
    }
    return out;
  }

  isWall(r, c) { return this.walls[r * this.width + c] === 1; }
  isStart(r, c) { return same(this.start, r, c); }
  isGoal(r, c) { return same(this.goal, r, c); }

  // Draw one cell in a mode: "wall", "free", "erase", "start" or "goal".
  // Walls are not drawn over the start or the goal; erase clears them too.
  apply(mode, r, c) {
    const i = r * this.width + c;
    if (mode === "wall" && !this.isStart(r, c) && !this.isGoal(r, c)) this.walls[i] = 1;
    else if (mode === "free") this.walls[i] = 0;
    else if (mode === "erase") {
      this.walls[i] = 0;
      if (this.isStart(r, c)) this.start = null;
      if (this.isGoal(r, c)) this.goal = null;
    } else if (mode === "start" || mode === "goal") {
      this.walls[i] = 0;
      const other = mode === "start" ? "goal" : "start";
      if (same(this[other], r, c)) this[other] = null;
      this[mode] = [r, c];
    }
  }
}

function same(cell, r, c) {
  return cell !== null && cell[0] === r && cell[1] === c;
}
