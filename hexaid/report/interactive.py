"""The report's interactive figure: d̂ against the load cell, zoom and pan, in one page.

:func:`interactive_disturbance` returns an HTML fragment: a ``<canvas>``, the data as inline
JSON (each series thinned by :func:`hexaid.plotting.envelope`, every peak kept) and a small
hand-written script that draws it and zooms and pans it.  Nothing is loaded from anywhere:
the page stays one self-contained file.

Controls: the mouse wheel zooms time about the pointer (with Shift: the value axis), a drag
pans, a double click resets; the value axis follows the data in view until it is zoomed by
hand.  The figure element carries its view as ``data-xmin``/``data-xmax`` (and
``data-draws``), so a test can read it back; opened with ``#selftest-zoom`` the page zooms
and pans itself once through the same event handlers (``data-selftest`` holds the views
before and after), which is how the headless-browser test checks that zooming works.
"""

from __future__ import annotations

import html
import json
import math

import numpy as np

from hexaid.core.rotations import norm_last
from hexaid.plotting import envelope

__all__ = ["interactive_disturbance", "figure_data"]

#: the series drawn: (label, ReportSeries attribute, colour, dash pattern, line width)
_SERIES = (("d̂ dob (paper's DOB)", "d_dob_mps2", "#1f77b4", [], 1.4),
           ("d̂ force (residual)", "d_force_mps2", "#2ca02c", [], 1.1),
           ("Q·d load cell", "q_d_mps2", "#d62728", [6, 3], 1.4),
           ("d load cell (raw)", "d_mps2", "#8c8c8c", [], 0.8))


def _clean(a: np.ndarray, digits: int) -> list:
    return [None if not math.isfinite(v) else round(float(v), digits) for v in a]


def figure_data(report, max_points: int = 6000) -> dict | None:
    """The figure's data: the series along the tether (or the 3-D magnitude), thinned.

    Returns
    -------
    dict or None
        ``series`` (``label``, ``color``, ``dash``, ``width``, ``t`` [s], ``y`` [m/s²]),
        ``pulls`` (onsets [s]), ``xlim`` [s], ``ylim`` [m/s²], ``ylabel``; None without
        series.
    """
    s = report.series
    if s is None:
        return None
    along = s.direction_ned is not None
    out = []
    lo, hi = math.inf, -math.inf
    for label, attr, color, dash, width in _SERIES:
        x = getattr(s, attr)
        y = s.along(x) if along else norm_last(x)
        t, y = envelope(s.t_s, y, max_points)
        if np.any(np.isfinite(y)):
            lo, hi = min(lo, float(np.nanmin(y))), max(hi, float(np.nanmax(y)))
        out.append({"label": label, "color": color, "dash": dash, "width": width,
                    "t": _clean(t, 4), "y": _clean(y, 4)})
    if not math.isfinite(lo):
        lo, hi = -1.0, 1.0
    pad = 0.05 * max(hi - lo, 1e-3)
    return {"series": out, "pulls": [round(p.onset_s, 4) for p in report.pulls],
            "xlim": [float(s.t_s[0]), float(s.t_s[-1])], "ylim": [lo - pad, hi + pad],
            "ylabel": ("along the tether [m/s²]" if along else "|d| (3-D) [m/s²]")}


_JS = r"""
(function(){
  var fig=document.getElementById('dist-fig'); if(!fig) return;
  var D=JSON.parse(document.getElementById('dist-data').textContent);
  var cv=fig.querySelector('canvas'), ctx=cv.getContext('2d');
  var M={l:62,r:14,t:34,b:38}, W=0, H=0, draws=0, yManual=false;
  var x0=D.xlim[0], x1=D.xlim[1], y0=D.ylim[0], y1=D.ylim[1];
  function size(){ W=cv.width=Math.max(320, Math.floor(cv.getBoundingClientRect().width)); H=cv.height=380; }
  function X(t){ return M.l+(t-x0)/(x1-x0)*(W-M.l-M.r); }
  function Y(v){ return H-M.b-(v-y0)/(y1-y0)*(H-M.t-M.b); }
  function T(px){ return x0+(px-M.l)/(W-M.l-M.r)*(x1-x0); }
  function V(py){ return y0+(H-M.b-py)/(H-M.t-M.b)*(y1-y0); }
  function ticks(a,b,n){
    var s=(b-a)/n, p=Math.pow(10,Math.floor(Math.log(s)/Math.LN10)), m=s/p;
    var st=(m<1.5?1:m<3?2:m<7?5:10)*p, out=[];
    for(var v=Math.ceil(a/st)*st; v<=b+st*1e-9; v+=st){ out.push(+v.toPrecision(10)); }
    return out;
  }
  function lower(arr,v){
    var lo=0,hi=arr.length;
    while(lo<hi){ var m=(lo+hi)>>1; if(arr[m]<v) lo=m+1; else hi=m; }
    return lo;
  }
  function fitY(){
    if(yManual) return;
    var lo=Infinity, hi=-Infinity;
    D.series.forEach(function(s){
      var a=Math.max(lower(s.t,x0)-1,0), b=Math.min(lower(s.t,x1)+1,s.t.length);
      for(var i=a;i<b;i++){ var v=s.y[i]; if(v===null) continue; if(v<lo) lo=v; if(v>hi) hi=v; }
    });
    if(lo<hi){ var p=0.06*(hi-lo); y0=lo-p; y1=hi+p; }
  }
  function draw(){
    ctx.clearRect(0,0,W,H); ctx.font='11px system-ui,sans-serif'; ctx.fillStyle='#222';
    ctx.strokeStyle='#e3e3e3'; ctx.lineWidth=1; ctx.setLineDash([]);
    ticks(x0,x1,8).forEach(function(t){
      var x=X(t); ctx.beginPath(); ctx.moveTo(x,M.t); ctx.lineTo(x,H-M.b); ctx.stroke();
      ctx.textAlign='center'; ctx.fillText(String(t),x,H-M.b+14);
    });
    ticks(y0,y1,6).forEach(function(v){
      var y=Y(v); ctx.beginPath(); ctx.moveTo(M.l,y); ctx.lineTo(W-M.r,y); ctx.stroke();
      ctx.textAlign='right'; ctx.fillText(String(v),M.l-6,y+4);
    });
    ctx.strokeStyle='#888'; ctx.strokeRect(M.l,M.t,W-M.l-M.r,H-M.t-M.b);
    ctx.textAlign='center'; ctx.fillText('t [s, log clock]',(M.l+W-M.r)/2,H-6);
    ctx.save(); ctx.translate(13,(M.t+H-M.b)/2); ctx.rotate(-Math.PI/2);
    ctx.fillText(D.ylabel,0,0); ctx.restore();
    ctx.save(); ctx.beginPath(); ctx.rect(M.l,M.t,W-M.l-M.r,H-M.t-M.b); ctx.clip();
    ctx.strokeStyle='#999'; ctx.setLineDash([2,3]);
    D.pulls.forEach(function(t){
      var x=X(t); ctx.beginPath(); ctx.moveTo(x,M.t); ctx.lineTo(x,H-M.b); ctx.stroke();
    });
    D.series.forEach(function(s){
      ctx.strokeStyle=s.color; ctx.lineWidth=s.width; ctx.setLineDash(s.dash); ctx.beginPath();
      var a=Math.max(lower(s.t,x0)-1,0), b=Math.min(lower(s.t,x1)+1,s.t.length), pen=false;
      for(var i=a;i<b;i++){
        var v=s.y[i]; if(v===null){ pen=false; continue; }
        var x=X(s.t[i]), y=Y(v); if(pen) ctx.lineTo(x,y); else ctx.moveTo(x,y); pen=true;
      }
      ctx.stroke();
    });
    ctx.restore(); ctx.setLineDash([]);
    var lx=M.l; ctx.textAlign='left';            /* legend above the plot: it covers no data */
    D.series.forEach(function(s){
      ctx.strokeStyle=s.color; ctx.lineWidth=2; ctx.setLineDash(s.dash); ctx.beginPath();
      ctx.moveTo(lx,14); ctx.lineTo(lx+22,14); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle='#222'; ctx.fillText(s.label,lx+26,18); lx+=34+ctx.measureText(s.label).width;
    });
    draws++;
    fig.setAttribute('data-xmin',x0.toFixed(4)); fig.setAttribute('data-xmax',x1.toFixed(4));
    fig.setAttribute('data-ymin',y0.toFixed(4)); fig.setAttribute('data-ymax',y1.toFixed(4));
    fig.setAttribute('data-draws',String(draws));
  }
  function zoom(px,py,f,yaxis){
    if(yaxis){ var v=V(py); y0=v+(y0-v)*f; y1=v+(y1-v)*f; yManual=true; }
    else { var t=T(px), span=(x1-x0)*f, full=D.xlim[1]-D.xlim[0];
      if(span>full){ x0=D.xlim[0]; x1=D.xlim[1]; } else { x0=t+(x0-t)*f; x1=x0+span; } fitY(); }
    draw();
  }
  cv.addEventListener('wheel',function(e){
    e.preventDefault(); var r=cv.getBoundingClientRect();
    zoom(e.clientX-r.left, e.clientY-r.top, e.deltaY<0?0.8:1.25, e.shiftKey);
  },{passive:false});
  var drag=null;
  cv.addEventListener('mousedown',function(e){ drag={x:e.clientX,y:e.clientY,x0:x0,x1:x1,y0:y0,y1:y1}; });
  window.addEventListener('mousemove',function(e){
    if(!drag) return; var dt=(e.clientX-drag.x)/(W-M.l-M.r)*(drag.x1-drag.x0);
    x0=drag.x0-dt; x1=drag.x1-dt;
    if(yManual){
      var dv=(e.clientY-drag.y)/(H-M.t-M.b)*(drag.y1-drag.y0); y0=drag.y0+dv; y1=drag.y1+dv;
    } else fitY();
    draw();
  });
  window.addEventListener('mouseup',function(){ drag=null; });
  cv.addEventListener('dblclick',function(){
    x0=D.xlim[0]; x1=D.xlim[1]; yManual=false; y0=D.ylim[0]; y1=D.ylim[1]; draw();
  });
  window.addEventListener('resize',function(){ size(); draw(); });
  size(); draw();
  if(location.hash==='#selftest-zoom'){
    var r=cv.getBoundingClientRect(), cx=r.left+r.width/2, cy=r.top+r.height/2;
    var before=[x0,x1];
    var wheel={deltaY:-120,clientX:cx,clientY:cy,bubbles:true,cancelable:true};
    cv.dispatchEvent(new WheelEvent('wheel',wheel));
    cv.dispatchEvent(new WheelEvent('wheel',wheel));
    var zoomed=[x0,x1];
    cv.dispatchEvent(new MouseEvent('mousedown',{clientX:cx,clientY:cy,bubbles:true}));
    window.dispatchEvent(new MouseEvent('mousemove',{clientX:cx+100,clientY:cy,bubbles:true}));
    window.dispatchEvent(new MouseEvent('mouseup',{clientX:cx+100,clientY:cy,bubbles:true}));
    fig.setAttribute('data-selftest',JSON.stringify({before:before,zoomed:zoomed,panned:[x0,x1]}));
  }
})();
"""


def interactive_disturbance(report) -> str:
    """The figure as an HTML fragment (``<figure id="dist-fig">``), or ``""`` without data."""
    d = figure_data(report)
    if d is None:
        return ""
    data = json.dumps(d, ensure_ascii=False, allow_nan=False).replace("</", "<\\/")
    caption = ("d̂ of the dob and force estimates against Q·d and the raw d of the load cell, "
               + ("along the tether" if report.series.direction_ned is not None
                  else "3-D magnitude")
               + " (dotted: pull onsets). Wheel: zoom time about the pointer (Shift: values); "
               "drag: pan; double click: reset.")
    return (f'<figure id="dist-fig" class="interactive">'
            f'<canvas style="width:100%;height:380px;border:1px solid #ddd;cursor:grab"></canvas>'
            f"<figcaption>{html.escape(caption)}</figcaption>"
            f'<script type="application/json" id="dist-data">{data}</script>'
            f"<script>{_JS}</script></figure>")
