/* gaitdeck: point viser's client at its websocket before the client reads the URL.
   The server fills in the configuration: {"mode": "proxy", "port": N, "path": "viser"}:
   the same host and port as this page, path ./viser (FastAPI checks it and forwards it to
   viser, whose own port refuses browsers). An explicit ?websocket=... wins. */
(function () {
  var cfg = __GAITDECK_CONFIG__;
  var q = new URLSearchParams(window.location.search);
  if (q.has("websocket")) return;
  var scheme = window.location.protocol === "https:" ? "wss://" : "ws://";
  var dir = window.location.pathname.replace(/[^/]*$/, "");
  var url = scheme + window.location.host + dir + cfg.path;
  q.set("websocket", url);
  window.history.replaceState(null, "", window.location.pathname + "?" + q.toString() + window.location.hash);
})();

/* gaitdeck: a key pressed on a focused slider moves the slider, not the camera too.
   viser's camera controls listen on the document for the arrow keys (and W A S D Q E) and
   skip only <input>/<textarea>/<select> targets, so an arrow key on a slider's handle (a
   <div role="slider">) also orbited the camera and re-rendered the 3D view for a while.
   The slider has handled the key by the time it bubbles to <html> (React listens on its
   root inside <body>); stopping it there keeps it from the document's listeners. Only the
   keydown: a keyup must still reach the camera, or a key held over the canvas could stick. */
document.documentElement.addEventListener("keydown", function (e) {
  var t = e.target;
  if (t && t.closest && t.closest('[role="slider"]')) e.stopPropagation();
});
