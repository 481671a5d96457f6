// The service's HTTP API, as the page uses it.  Paths are relative to the page
// (/ui/), so the page works behind a path prefix too.  Every refusal of the
// service is {"error": {status, type, field, message}}; it is thrown as ApiError.

export class ApiError extends Error {
  constructor({ status, type, field, message }) {
    super(message);
    Object.assign(this, { status, type, field });
  }
}

async function call(path, init = {}) {
  let res;
  try {
    res = await fetch(path, init);
  } catch (err) {
    const message = `the service did not answer (${err.message})`;
    throw new ApiError({ status: 0, type: "network", field: null, message });
  }
  if (res.ok) return res;
  let body = null;
  try {
    body = await res.json();
  } catch {
    // not the service's JSON (a proxy's page, say): report the status alone
  }
  throw new ApiError(body?.error ?? { status: res.status, type: "http", field: null, message: `HTTP ${res.status}` });
}

// {models: [card, ...], max_side: the largest maze side the service plans}
export async function models() {
  return (await call("../models")).json();
}

export async function families() {
  return (await (await call("../mazes/families")).json()).families;
}

// {family, seed, maze: {walls, start, goal}}
export async function randomMaze(family, height, width, seed) {
  const query = new URLSearchParams({ family, height, width, seed });
  return (await call(`../mazes/random?${query}`)).json();
}

// POST /plan: source is {rows} (grid rows, sent as JSON) or {png} (a File, sent as image/png);
// options go in the query string, so a seed of any size reaches the service digit for digit.
export async function plan(source, query, accept = "application/json") {
  const init = source.png
    ? { method: "POST", body: source.png, headers: { "content-type": "image/png", accept } }
    : { method: "POST", body: JSON.stringify({ maze: { grid: source.rows } }),
        headers: { "content-type": "application/json", accept } };
  const res = await call(`../plan?${query}`, init);
  return accept === "image/png" ? res.blob() : res.json();
}
