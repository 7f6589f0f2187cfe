var gd = document.getElementById('{plot_id}');
var times = __FRAME_TIMES__;
gd.on('plotly_click', function (ev) {
  var p = ev && ev.points && ev.points[0];
  if (!p || !p.xaxis || ['x3', 'x4', 'x5'].indexOf(p.xaxis._id) < 0) { return; }
  var best = 0;
  for (var m = 1; m < times.length; m++) {
    if (Math.abs(times[m] - p.x) < Math.abs(times[best] - p.x)) { best = m; }
  }
  Plotly.animate(gd, ['f' + best], {mode: 'immediate', frame: {duration: 0, redraw: true},
                                   transition: {duration: 0}});
});
