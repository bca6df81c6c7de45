/* gaitdeck: point viser's client at its websocket before the client reads the URL.
   The server fills in the configuration: {"mode": "proxy" | "direct", "port": N, "path": "viser"}.
   proxy:  the same host and port as this page, path ./viser (FastAPI forwards it to viser);
   direct: viser's own port on this page's host name. An explicit ?websocket=... wins. */
(function () {
  var cfg = __GAITDECK_CONFIG__;
  var q = new URLSearchParams(window.location.search);
  if (q.has("websocket")) return;
  var scheme = window.location.protocol === "https:" ? "wss://" : "ws://";
  var url;
  if (cfg.mode === "proxy") {
    var dir = window.location.pathname.replace(/[^/]*$/, "");
    url = scheme + window.location.host + dir + cfg.path;
  } else {
    url = scheme + window.location.hostname + ":" + cfg.port;
  }
  q.set("websocket", url);
  window.history.replaceState(null, "", window.location.pathname + "?" + q.toString() + window.location.hash);
})();
