// Play, pause and scrub through the steps of a plan's trajectory (x̂₀ per step).

const RUN_MS = 2000; // a whole run plays in about this long...
const MIN_FRAME_MS = 60; // ...but no step shows for less

export class Player {
  // button: play/pause; slider: <input type=range>; label: <output>; draw(frame): paint one step
  constructor({ button, slider, label, draw }) {
    Object.assign(this, { button, slider, label, draw, frames: [], timer: null });
    button.addEventListener("click", () => (this.timer ? this.pause() : this.play()));
    slider.addEventListener("input", () => {
      this.pause();
      this.show(Number(slider.value));
    });
  }

  // New frames: shown from the first step, played unless the user asked for less motion.
  load(frames) {
    this.pause();
    this.frames = frames;
    this.slider.max = String(frames.length - 1);
    this.slider.disabled = this.button.disabled = false;
    const still = window.matchMedia("(prefers-reduced-motion: reduce)").matches;
    this.show(still ? frames.length - 1 : 0);
    if (!still) this.play();
  }

  clear() {
    this.pause();
    this.frames = [];
    this.slider.max = this.slider.value = "0";
    this.slider.disabled = this.button.disabled = true;
    this.label.textContent = "—";
  }

  show(i) {
    this.slider.value = String(i);
    this.label.textContent = `step ${i + 1} of ${this.frames.length}`;
    this.draw(this.frames[i]);
  }

  play() {
    if (Number(this.slider.value) >= this.frames.length - 1) this.show(0); // from the start again
    this.button.textContent = "Pause";
    const ms = Math.max(MIN_FRAME_MS, RUN_MS / this.frames.length);
    this.timer = setInterval(() => {
      const next = Number(this.slider.value) + 1;
      this.show(next);
      if (next >= this.frames.length - 1) this.pause(); // stopped on the last step, not a tick after it
    }, ms);
  }

  pause() {
    clearInterval(this.timer);
    this.timer = null;
    this.button.textContent = "Play";
  }
}
