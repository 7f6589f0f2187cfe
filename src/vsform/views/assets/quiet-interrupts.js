window.addEventListener('unhandledrejection', function (ev) {
  if (ev.reason === undefined) { ev.preventDefault(); }
});
