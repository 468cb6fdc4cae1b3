// tail-buffet report: what a browser met (script errors, each image's and plot's drawn size),
// left in a hidden pre#self-check for the browser test (test_report.py).
window.__report={errors:[],images:[],plots:[]};
window.addEventListener('error',function(e){window.__report.errors.push(String(e.message||e))},true);
window.addEventListener('load',function(){
 document.querySelectorAll('img').forEach(function(i){window.__report.images.push([i.alt,i.naturalWidth,i.naturalHeight])});
 document.querySelectorAll('.plot').forEach(function(p){var s=p.querySelector('svg.main-svg');
  window.__report.plots.push([p.id,s?s.getBoundingClientRect().width:0,s?s.getBoundingClientRect().height:0])});
 var d=document.documentElement;window.__report.overflow=d.scrollWidth-d.clientWidth;
 window.__report.widest=[];document.querySelectorAll('body *').forEach(function(e){
  var r=e.getBoundingClientRect();if(r.right>d.clientWidth+1)window.__report.widest.push(
   [e.tagName,e.id||e.className||'',Math.round(r.right)])});
 window.__report.widest=window.__report.widest.slice(0,5);
 var out=document.createElement('pre');out.id='self-check';out.style.display='none';
 out.textContent=JSON.stringify(window.__report);document.body.appendChild(out);});
