// usarteam study mode: the participant's screens on top of the operator console (console.js).
// Start page (participant ID), between-trials screens, the questionnaire, the end. The server
// (usarteam/ui/study.py) decides every step and checks every answer; this page only shows them.
(() => {
  "use strict";

  const C = window.usarConsole;
  const ST = { status: null, error: "", sent: false };
  window.usarStudy = ST; // read by the end-to-end tests

  const root = document.createElement("div");
  root.id = "study";
  root.innerHTML = '<div id="study-box"></div>';
  document.body.appendChild(root);
  const box = root.firstChild;

  function esc(s) {
    return String(s).replace(/[&<>"']/g, (ch) =>
      ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[ch]);
  }

  const MODE_TEXT = {
    semi: "The robots explore on their own (semi-autonomous, MAXQ controller). When one needs " +
      "help an alert appears: take that robot over (T / gamepad A), help it, and hand it back " +
      "(B) with one input.",
    teleop: "You drive every robot yourself (teleoperation), one at a time: select a robot " +
      "(Tab / RB), drive it (W A S D / left stick) and tag the victims you see (G / X).",
  };

  function fmtMinutes(s) {
    const m = s / 60;
    return m >= 1 ? `${m.toFixed(m < 10 ? 1 : 0).replace(/\.0$/, "")} min` : `${Math.round(s)} s`;
  }

  function render(st) {
    if (ST.status && st.version < ST.status.version) return; // an older screen, overtaken
    ST.status = st;
    const phase = st.phase;
    C.suspended = phase !== "trial";
    root.className = phase === "trial" ? "hidden" : "";
    document.body.dataset.studyPhase = phase;
    const err = `<p id="study-error" class="study-error">${esc(ST.error)}</p>`;
    const observer = C.role === "observer"
      ? "<p class='study-note'>This tab observes: the participant's tab answers.</p>" : "";
    let html = "";
    if (phase === "welcome") {
      const fixed = st.fixed_participant;
      html = "<h1>Welcome to the study</h1>" +
        "<p>You will supervise teams of search-and-rescue robots exploring a collapsed building, " +
        "first in a short training run, then in several trials. Explore as much of the scene " +
        "as you can and find as many victims as you can; there is no time limit: end each " +
        "mission (Shift+E / gamepad Back) when you judge the scene explored.</p>" +
        '<label for="study-participant">Participant ID</label> ' +
        `<input id="study-participant" maxlength="32" autocomplete="off" spellcheck="false" ` +
        `value="${esc(fixed || "")}" ${fixed ? "readonly" : ""}> ` +
        '<button id="study-begin">Begin</button>' +
        "<p class='study-note'>Letters, digits, '_', '.' or '-' (at most 32). " +
        "If you took part before, use the same ID: you continue where you stopped.</p>";
    } else if (phase === "between") {
      const c = st.condition;
      const head = c.training
        ? `<h1>Training run</h1><p class="study-big">${c.robots} robots, ${esc(c.mode_name)} mode</p>` +
          `<p><b>This is a short practice run (at most ${fmtMinutes(c.time_limit_s)} of mission ` +
          "time); it does not count.</b> Try every control: select robots, take one over, drive " +
          "it, tag a victim, hand it back. The keys are listed on the console.</p>"
        : `<h1>Trial ${c.number} of ${st.total}</h1>` +
          `<p class="study-big">${esc(c.mode_name)} mode, ${c.robots} robots</p>` +
          (c.new_block ? `<p class="study-block">A new block begins: from now on the ` +
            `${esc(c.mode_name)} mode.</p>` : "");
      html = head + `<p>${esc(MODE_TEXT[c.mode] || "")}</p>` +
        `<p class="study-note">${st.completed} of ${st.total} trials done. Participant ${esc(st.participant)}.</p>` +
        '<button id="study-next">Begin</button>';
    } else if (phase === "questionnaire") {
      const q = st.questionnaire;
      const sc = q.scale;
      const values = [];
      for (let v = sc.min; v <= sc.max; v++) values.push(v);
      const label = (v) => sc.labels[v - sc.min] || "";
      html = `<h1>Questionnaire: the ${esc(q.mode_name)} mode</h1>` +
        `<p>Think of the trials in the <b>${esc(q.mode_name)}</b> mode. How much do you agree with ` +
        `each statement? (${sc.min} = ${esc(label(sc.min))} ... ${sc.max} = ${esc(label(sc.max))})</p>` +
        '<form id="study-form"><table class="likert"><thead><tr><th></th>' +
        values.map((v) => `<th>${v}<br><small>${esc(label(v))}</small></th>`).join("") +
        "</tr></thead><tbody>" +
        q.items.map((it, i) => `<tr data-item="${esc(it.id)}"><td>${i + 1}. ${esc(it.text)}</td>` +
          values.map((v) => `<td><input type="radio" name="${esc(it.id)}" value="${v}" ` +
            `aria-label="${esc(it.id)} ${v}"></td>`).join("") + "</tr>").join("") +
        "</tbody></table></form>" +
        (q.modes_left.length > 1 ? `<p class="study-note">Then the same statements for the ` +
          `${esc(q.modes_left_names.slice(1).join(", "))} mode.</p>` : "") +
        '<button id="study-submit">Submit answers</button>';
    } else if (phase === "done") {
      html = "<h1>Thank you</h1><p class='study-big'>The study is complete.</p>" +
        `<p>Participant ${esc(st.participant || "")}: ${st.completed} of ${st.total} trials and the ` +
        "questionnaire are saved. You may close this window.</p>";
    }
    box.innerHTML = html + err + observer;
    const input = document.getElementById("study-participant");
    if (input && !input.readOnly) input.focus();
  }

  function showError(text) {
    ST.error = text;
    const el = document.getElementById("study-error");
    if (el) el.textContent = text;
  }

  async function request(type, fields = {}) {
    showError("");
    const rep = await C.send(type, fields);
    if (rep.type === "error") showError(rep.message);
    else if (rep.study) render(rep.study);
    return rep;
  }

  function begin() {
    const input = document.getElementById("study-participant");
    request("study_begin", { participant: input ? input.value.trim() : "" });
  }

  function submit() {
    const q = ST.status && ST.status.questionnaire;
    if (!q) return;
    const answers = {};
    const missing = [];
    for (const it of q.items) {
      const el = box.querySelector(`input[name="${CSS.escape(it.id)}"]:checked`);
      if (el) answers[it.id] = Number(el.value);
      else missing.push(it.id);
    }
    if (missing.length) {
      for (const tr of box.querySelectorAll("tr[data-item]")) {
        tr.classList.toggle("missing", missing.includes(tr.dataset.item));
      }
      showError(`Please answer every statement (${missing.length} left).`);
      return;
    }
    request("study_answers", { mode: q.mode, answers });
  }

  C.listeners.push((msg) => {
    if (msg.type === "study") render(msg);
    else if (msg.type === "ack" && msg.about === "hello") C.send("study_status").then((r) => {
      if (r.study) render(r.study);
    });
  });

  root.addEventListener("click", (e) => {
    const t = e.target;
    if (!(t instanceof Element)) return;
    if (t.id === "study-begin") begin();
    else if (t.id === "study-next") request("study_next");
    else if (t.id === "study-submit") submit();
  });
  root.addEventListener("change", (e) => {
    const tr = e.target instanceof Element ? e.target.closest("tr.missing") : null;
    if (!tr) return;
    tr.classList.remove("missing");
    const left = box.querySelectorAll("tr.missing").length;
    showError(left ? `Please answer every statement (${left} left).` : "");
  });
  root.addEventListener("keydown", (e) => {
    if (e.key === "Enter" && e.target && e.target.id === "study-participant") begin();
    e.stopPropagation();
  });
})();
