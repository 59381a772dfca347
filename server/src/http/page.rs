//! The plain web page at `/`: the jobs with their plan, progress and results, the workers seen
//! in the last minute, and per job (on a click, or `/#job=ID`) its levels, a plot of the
//! base level's running means and the workers that computed it (builds, batches, retries), all refreshed every few seconds. The page itself holds no data
//! and is served without a token; it reads `/v1/jobs`, `/v1/workers` and
//! `/v1/jobs/{id}/configs` with the client token typed into it, kept in the browser's session
//! storage for that tab (shown as "in use" after a reload; "forget" drops it). A form submits
//! a new job (particle, phi, a target or per-coefficient targets, H(q)) and shows the atlas's
//! estimate from `/v1/estimate` as the values are typed. No external
//! script, style or font: the plots are inline SVG.

pub const PAGE: &str = r##"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>csm jobs</title>
<style>
body{font-family:system-ui,sans-serif;margin:2em;color:#222}
table{border-collapse:collapse;width:100%}td,th{border-bottom:1px solid #ddd;padding:4px 8px;text-align:left;vertical-align:top}
.bar{background:#eee;width:160px;height:12px;display:inline-block}.fill{background:#4a8;height:12px}
.status-failed{color:#b22}.status-succeeded{color:#282}.status-canceled{color:#888}.small{font-size:85%;color:#666}.warn{color:#a60}.pending{opacity:.45}
pre{background:#f6f6f6;padding:8px;max-height:30em;overflow:auto}
#detail{border-top:2px solid #4a8;margin-top:1.5em;padding-top:.5em}.plots svg{margin:0 12px 12px 0;border:1px solid #ddd;background:#fff}
.axis{font-size:10px;fill:#555}.band{fill:#4a8;fill-opacity:.25}.mean{fill:none;stroke:#286;stroke-width:1.5}
</style></head><body>
<h1>csm jobs</h1>
<p class="small">Short-time transport coefficients of core-shell suspensions: each value is relative to the isolated particle
(Dt/D0t, Dr/D0r, K = U/U0) or to the solvent (eta_inf/eta0), shown as value &plusmn; standard error, then the systematic error
and the finite-size term included (fs). Fields: <a href="/v1/openapi.json">/v1/openapi.json</a>.</p>
<p class="small">Client token (needed when the server was started with one): <input id="token" type="password" size="24">
<button id="use" onclick="saveToken()">use</button> <button onclick="forgetToken()">forget</button> <span id="tokenstate"></span>
(kept in this tab's session storage)</p>
<form id="newjob" onsubmit="submitJob(event)"><fieldset><legend>New job</legend>
gamma = a/b <input id="f-gamma" name="gamma" size="6" value="0.9" oninput="preview()">
y = &kappa;b <input id="f-y" name="y" size="6" value="10" oninput="preview()" title="a number >= 0, or inf">
phi <input id="f-phi" name="phi" size="6" value="0.2" oninput="preview()">
target <input id="f-target" name="target" size="6" value="0.02" oninput="preview()" title="relative total error of every coefficient">
per coefficient <input id="f-targets" name="targets" size="18" placeholder="dt=0.005,k=0.02" oninput="preview()">
<label><input id="f-hq" type="checkbox"> H(q)</label>
<label><input id="f-compute" type="checkbox"> compute even if the atlas meets the target</label>
<button id="f-submit" type="submit">submit</button>
<div id="estimate" class="small">the atlas's estimate appears here as you type</div>
<div id="submitted" class="small"></div></fieldset></form>
<p id="msg"></p>
<p id="workers" class="small"></p>
<table><thead><tr><th>id</th><th>status</th><th>particle</th><th>plan</th><th>progress</th><th>Dt/D0t</th><th>Dr/D0r</th><th>K</th><th>eta/eta0</th><th></th></tr></thead>
<tbody id="jobs"></tbody></table>
<div id="detail" hidden></div>
<script>
function token(){return sessionStorage.getItem('csmToken');}
function headers(){const t=token();return t?{'Authorization':'Bearer '+t}:{};}
function showToken(){document.getElementById('tokenstate').textContent=token()?'a token is in use':'no token';}
function saveToken(){sessionStorage.setItem('csmToken',document.getElementById('token').value);document.getElementById('token').value='';showToken();load();}
function forgetToken(){sessionStorage.removeItem('csmToken');showToken();load();}
function esc(s){return String(s).replace(/[&<>"]/g,c=>({'&':'&amp;','<':'&lt;','>':'&gt;','"':'&quot;'}[c]));}
function num(v,d){return v==null?'':Number(v).toFixed(d);}
function fmt(e){
  if(!e)return '';
  let s=num(e.value,5)+(e.stderr!=null?' &plusmn; '+num(e.stderr,5):'');
  if(e.systematic!=null)s+='<div class="small">syst '+num(e.systematic,5)+'</div>';
  if(e.finite_size!=null)s+='<div class="small">fs '+(e.finite_size>=0?'+':'')+num(e.finite_size,5)+'</div>';
  if(e.met!=null)s+='<div class="small '+(e.met?'':'warn')+'">total '+(100*e.total/Math.abs(e.value)).toFixed(2)+' % of target '+(100*e.target).toFixed(2)+' %: '+(e.met?'met':'NOT met')+'</div>';
  return s;
}
function plan(j){
  if(j.spec.answered_by)return 'answered from the '+esc(j.spec.answered_by)+' (no configuration)<div class="small">seed '+j.spec.seed+(j.spec.target!=null?', target '+j.spec.target:'')+'</div>';
  return j.spec.plan.map(l=>'N '+l.n+', L '+l.order+(l.reference_order!=null?'&minus;'+l.reference_order:'')+', '+l.configs+(l.two_body?', 2b':'')).join('<br>')+
    '<div class="small">seed '+j.spec.seed+(j.spec.target!=null?', target '+j.spec.target:'')+'</div>';
}
function times(j){return '<div class="small">submitted '+esc(j.created_at)+(j.started_at?'<br>started '+esc(j.started_at):'')+(j.finished_at?'<br>finished '+esc(j.finished_at):'')+'</div>';}
function partial(j){
  // Running or canceled: the base level's running means, so far.
  const l=j.result.levels[0];if(!l||!l.dt)return ['','','',''];
  const s=x=>x?'<span class="small">so far</span> '+num(x.mean,5)+(x.stderr!=null?' &plusmn; '+num(x.stderr,5):''):'';
  return [s(l.dt),s(l.dr),s(l.k),s(l.eta)];
}
let selected=null;
function running(xs){
  // Welford's running mean and standard error of the mean, in index order.
  let n=0,mean=0,m2=0;const out=[];
  for(const x of xs){n++;const d=x-mean;mean+=d/n;m2+=d*(x-mean);out.push({n:n,mean:mean,se:n>1?Math.sqrt(m2/(n-1)/n):0});}
  return out;
}
function plot(name,pts){
  const W=280,H=170,L=58,R=10,T=20,B=28;
  if(pts.length===0)return '';
  let lo=Infinity,hi=-Infinity;for(const p of pts){lo=Math.min(lo,p.mean-p.se);hi=Math.max(hi,p.mean+p.se);}
  if(hi-lo<1e-12){hi+=1e-6;lo-=1e-6;}
  const pad=(hi-lo)*0.08;lo-=pad;hi+=pad;
  const n=pts.length,x=i=>L+(n>1?(W-L-R)*(i/(n-1)):(W-L-R)/2),y=v=>T+(H-T-B)*(hi-v)/(hi-lo);
  const up=pts.map((p,i)=>x(i).toFixed(1)+','+y(p.mean+p.se).toFixed(1));
  const down=pts.map((p,i)=>x(i).toFixed(1)+','+y(p.mean-p.se).toFixed(1)).reverse();
  const line=pts.map((p,i)=>(i?'L':'M')+x(i).toFixed(1)+','+y(p.mean).toFixed(1)).join('');
  const last=pts[n-1];
  return '<svg class="plot" data-name="'+name+'" data-count="'+n+'" width="'+W+'" height="'+H+'" viewBox="0 0 '+W+' '+H+'" role="img" aria-label="'+name+' running mean">'+
    '<text x="'+L+'" y="13" font-size="12">'+name+': '+last.mean.toFixed(5)+(n>1?' &plusmn; '+last.se.toFixed(5):'')+'</text>'+
    '<polygon class="band" points="'+up.concat(down).join(' ')+'"/><path class="mean" d="'+line+'"/>'+
    '<line x1="'+L+'" y1="'+T+'" x2="'+L+'" y2="'+(H-B)+'" stroke="#999"/><line x1="'+L+'" y1="'+(H-B)+'" x2="'+(W-R)+'" y2="'+(H-B)+'" stroke="#999"/>'+
    '<text class="axis" x="'+(L-4)+'" y="'+(T+4)+'" text-anchor="end">'+hi.toPrecision(4)+'</text>'+
    '<text class="axis" x="'+(L-4)+'" y="'+(H-B)+'" text-anchor="end">'+lo.toPrecision(4)+'</text>'+
    '<text class="axis" x="'+L+'" y="'+(H-B+12)+'">1</text><text class="axis" x="'+(W-R)+'" y="'+(H-B+12)+'" text-anchor="end">'+n+'</text>'+
    '<text class="axis" x="'+((L+W-R)/2)+'" y="'+(H-4)+'" text-anchor="middle">configurations done</text></svg>';
}
function summary(x){return x?num(x.mean,5)+(x.stderr!=null?' &plusmn; '+num(x.stderr,5):''):'';}
function levels(j){
  const rows=j.result.levels.map((l,i)=>{
    const s=l.level,diff=s.reference_order!=null;
    return '<tr><td>'+i+'</td><td>N '+s.n+', L '+s.order+(diff?' &minus; L '+s.reference_order+' (difference)':'')+(s.two_body?', two-body':'')+'</td>'+
      '<td>'+l.configs+'/'+s.configs+'</td><td>'+summary(l.dt)+'</td><td>'+summary(l.dr)+'</td><td>'+summary(l.k)+'</td><td>'+summary(l.eta)+'</td>'+
      '<td>'+(l.residual_max!=null?Number(l.residual_max).toExponential(1):'')+'</td><td>'+num(l.solve_seconds,2)+'</td></tr>';
  }).join('');
  return '<table class="levels"><thead><tr><th>level</th><th>theory</th><th>configs</th><th>Dt/D0t</th><th>Dr/D0r</th><th>K</th><th>eta/eta0</th><th>max residual</th><th>solve s</th></tr></thead><tbody>'+rows+'</tbody></table>'+
    '<p class="small">Level averages are of the finite periodic system (no finite-size term); a difference level averages X(L) &minus; X(reference L) per configuration.</p>';
}
function build(b){return b?esc(b.version)+' <span class="small">'+esc(b.commit.slice(0,12))+(b.dirty?' (dirty)':'')+', numerics '+esc(b.numerics)+'</span>':'<span class="small">not recorded</span>';}
function fleet(j){
  // Who computed the job: per worker its build, merged batches, solve time and retried leases.
  const p=j.result.provenance,ws=p.workers||[];
  const head='<h3>Workers</h3><p class="small">Server build '+build(p.build)+'. A retry is a lease that did not end merged: released (the worker stopped), failed, expired (no heartbeat: the worker died or its link was cut) or canceled; a stale post is a late result refused.</p>';
  if(!ws.length)return head+'<p class="small">no lease handed out yet</p>';
  const rows=ws.map(w=>'<tr class="fleet-worker"><td>'+esc(w.worker)+'</td><td>'+esc(w.host||'')+'</td><td>'+build(w.build)+'</td><td>'+w.batches+'</td><td>'+w.configurations+'</td><td>'+num(w.solve_seconds,2)+'</td>'+
    '<td>'+w.retries+(w.retries?' <span class="small">('+[['released',w.released],['failed',w.failed],['expired',w.expired],['canceled',w.canceled]].filter(x=>x[1]).map(x=>x[1]+' '+x[0]).join(', ')+')</span>':'')+'</td><td>'+w.stale_posts+'</td></tr>').join('');
  return head+'<table class="fleet"><thead><tr><th>worker</th><th>host</th><th>build</th><th>batches</th><th>configs</th><th>solve s</th><th>retries</th><th>stale posts</th></tr></thead><tbody>'+rows+'</tbody></table>';
}
async function show(id){selected=id;history.replaceState(null,'','#job='+id);await detail();}
function pm(e){if(!e)return '&ndash;';return e.systematic==null?e.value.toFixed(4)+' &plusmn; '+(e.stderr||0).toFixed(4)+' (systematic unknown)':e.value.toFixed(4)+' &plusmn; '+Math.hypot(e.stderr||0,e.systematic).toFixed(4);}
function hqPlot(h){
  const W=580,H=220,L=40,R=110,T=12,B=30,sh=h.shells;if(!sh.length)return '';
  const qmax=sh[sh.length-1].q,keys=[['h','H(q)','#1f77b4'],['s','S(q)','#ff7f0e'],['d_over_d0','D(q)/D0','#2ca02c']];
  let hi=0;for(const s of sh)for(const [k] of keys)hi=Math.max(hi,s[k].value);hi*=1.05;
  const x=q=>L+(W-L-R)*q/qmax,y=v=>T+(H-T-B)*(hi-v)/hi;
  let out='<svg class="hq" width="'+W+'" height="'+H+'" viewBox="0 0 '+W+' '+H+'" role="img" aria-label="H(q), S(q) and D(q)/D0">';
  out+='<line x1="'+L+'" y1="'+(H-B)+'" x2="'+(W-R)+'" y2="'+(H-B)+'" stroke="#888"/><text x="'+((W-R+L)/2)+'" y="'+(H-8)+'" font-size="11">q b (0 to '+qmax.toFixed(1)+')</text>';
  keys.forEach(([k,name,col],i)=>{
    out+='<path fill="none" stroke="'+col+'" stroke-width="1.5" d="'+sh.map((s,j)=>(j?'L':'M')+x(s.q).toFixed(1)+','+y(s[k].value).toFixed(1)).join('')+'"/>';
    out+='<text x="'+(W-R+8)+'" y="'+(T+14+16*i)+'" font-size="11" fill="'+col+'">'+name+'</text>';
  });
  for(const v of [0,1,2,3])if(v<=hi)out+='<text x="4" y="'+(y(v)+4).toFixed(1)+'" font-size="10">'+v+'</text>';
  return out+'</svg>';
}
function hqSection(h){
  if(!h)return '';
  const p=h.peak;
  return '<h3>Hydrodynamic function (q b &le; '+h.q_max+', finite-size term '+h.finite_size.toFixed(4)+' S(q) included)</h3>'+
    '<div class="small">'+(p?'peak of S(q) at q_m b = '+p.q.toFixed(3)+': H(q_m) = '+pm(p.h)+', S(q_m) = '+pm(p.s)+'; ':'')+
    'Dc/D0t = K/S(0) = '+pm(h.dc)+'; (Dt/D0t)(eta_inf/eta0) = '+pm(h.gse)+'</div>'+hqPlot(h);
}
async function detail(){
  if(selected==null)return;
  const d=document.getElementById('detail');const id=selected;
  const r=await fetch('/v1/jobs/'+id,{headers:headers()});
  if(!r.ok){d.hidden=false;d.textContent='GET /v1/jobs/'+id+': '+r.status;return;}
  const j=await r.json();
  let plots='';
  const c=await fetch('/v1/jobs/'+id+'/configs?level=0',{headers:headers()});
  if(c.ok){
    const cs=(await c.json()).configs;
    const keys=[['dt','Dt/D0t'],['dr','Dr/D0r'],['k','K'],['eta','eta_inf/eta0']];
    for(const [k,name] of keys){const xs=cs.map(v=>v[k]).filter(v=>v!=null);if(xs.length)plots+=plot(name,running(xs));}
  }
  d.hidden=false;
  d.innerHTML='<h2>job '+id+' <span class="status-'+j.status+'">'+j.status+'</span> <a class="small" href="/v1/jobs/'+id+'">JSON</a> '+
    '<a class="small" href="/v1/jobs/'+id+'/batches">batches</a> <a class="small" href="#" onclick="closeDetail();return false">close</a></h2>'+
    levels(j)+'<h3>Base level: running mean &plusmn; standard error against configurations done</h3><div class="plots">'+
    (plots||'<span class="small">no configuration merged yet</span>')+'</div>'+hqSection(j.result.hq)+fleet(j)+
    '<details><summary>JSON</summary><pre>'+esc(JSON.stringify(j,null,1))+'</pre></details>';
}
function closeDetail(){selected=null;history.replaceState(null,'','#');document.getElementById('detail').hidden=true;}
async function workers(){
  const r=await fetch('/v1/workers',{headers:headers()});const el=document.getElementById('workers');
  if(!r.ok){el.textContent='';return;}
  const w=await r.json();
  el.innerHTML=w.workers.length?'Workers seen in the last '+w.window_seconds+' s: '+w.workers.length+' &mdash; '+
    w.workers.map(x=>esc(x.worker)+(x.batch_id!=null?' (job '+x.job_id+', batch '+x.batch_id+')':' (idle)')).join(', '):
    'No worker seen in the last '+w.window_seconds+' s: jobs wait until one runs (<code>csm work --server URL</code>).';
}
async function cancelJob(id){
  const r=await fetch('/v1/jobs/'+id+'/cancel',{method:'POST',headers:Object.assign({'content-type':'application/json'},headers()),body:'{}'});
  if(!r.ok)document.getElementById('msg').textContent='cancel job '+id+': '+r.status;load();
}
function row(j){
  const p=j.progress,pc=p.total?100*p.done/p.total:0,c=j.result.coefficients,x=j.result.extrapolation;
  const cells=c?[fmt(c.dt),fmt(c.dr),fmt(c.k),fmt(c.eta)]:partial(j);
  let note=x?'<div class="small">'+esc(x.note)+'</div>':'';
  if(x&&x.warnings)for(const w of x.warnings)note+='<div class="small warn">'+esc(w)+'</div>';
  if(x&&x.stopping)note+='<div class="small">stopped: '+esc(x.stopping)+'</div>';
  if(j.spec.planner)note+='<div class="small planner">plan: '+esc(j.spec.planner.reason)+'</div>';
  if(j.error)note+='<div class="small">'+esc(j.error)+'</div>';
  const live=j.status==='queued'||j.status==='running';
  return '<tr><td><a href="#" onclick="show('+j.id+');return false">'+j.id+'</a></td><td class="status-'+j.status+'">'+j.status+'</td>'+
    '<td>gamma '+j.spec.gamma+'<br>y '+esc(j.spec.y)+'<br>phi '+j.spec.phi+'</td><td>'+plan(j)+'</td>'+
    '<td><span class="bar"><div class="fill" style="width:'+pc.toFixed(1)+'%"></div></span> '+p.done+'/'+p.total+
    (p.preparing?' <span class="small">(preparing two-body tables)</span>':'')+times(j)+note+'</td>'+
    '<td>'+cells.join('</td><td>')+'</td><td>'+(live?'<button onclick="cancelJob('+j.id+')">cancel</button>':'')+'</td></tr>';
}
async function load(){
  try{
    const r=await fetch('/v1/jobs?limit=100',{headers:headers()});
    if(!r.ok){document.getElementById('msg').textContent='GET /v1/jobs: '+r.status+(r.status===401?' (give the client token above)':'');return;}
    document.getElementById('msg').textContent='';
    const list=await r.json();
    document.getElementById('jobs').innerHTML=list.results.map(row).join('');
    await workers();
    await detail();
  }catch(e){document.getElementById('msg').textContent=String(e);}
}
function formTargets(){
  const t=document.getElementById('f-targets').value.trim();if(!t)return null;
  const out={};for(const part of t.split(',')){const [k,v]=part.split('=');out[k.trim()]=Number(v);}return out;
}
function formValue(id){const v=document.getElementById(id).value.trim();return v==='inf'?'inf':Number(v);}
let previewSeq=0;
async function preview(){
  const seq=++previewSeq;const el=document.getElementById('estimate');
  const q=new URLSearchParams({gamma:document.getElementById('f-gamma').value.trim(),y:document.getElementById('f-y').value.trim(),phi:document.getElementById('f-phi').value.trim()});
  const t=document.getElementById('f-target').value.trim();if(t)q.set('target',t);
  // The shown estimate is dimmed until the answer to what is typed now arrives, and names
  // the query it answers: never older numbers under newer input.
  el.classList.add('pending');
  try{
    const r=await fetch('/v1/estimate?'+q,{headers:headers()});const body=await r.json();
    if(seq!==previewSeq)return;
    if(!r.ok){el.textContent='atlas: '+(body.message||r.status);return;}
    const names={dt:'Dt/D0t',dr:'Dr/D0r',k:'K',eta:'eta_inf/eta0'};
    el.innerHTML='atlas estimate: '+Object.entries(body.coefficients).map(([k,v])=>'<span class="atlas-value" data-q="'+k+'">'+names[k]+' = '+v.value.toFixed(4)+' &plusmn; '+v.total.toFixed(4)+' ('+(100*v.total/Math.abs(v.value)).toFixed(2)+' %)</span>').join(', ')+
      (body.atlas.dense_from!=null&&!body.extrapolated&&body.nodes.some(w=>w.phi>=body.atlas.dense_from&&w.weight!==0)?' &mdash; dense band: read from nodes at the looser targets '+JSON.stringify(body.atlas.dense_node_targets):'')+
      (body.extrapolated?' &mdash; <b class="warn">extrapolated beyond the atlas&rsquo;s nodes (phi &gt; '+body.atlas.phi_max+'): a preview, the job is computed</b>':body.job_needed==null?'':body.job_needed?' &mdash; <b class="warn">a job is needed for this target</b>':' &mdash; <b>the atlas meets this target: the job is answered at once</b>');
  }catch(e){if(seq===previewSeq)el.textContent=String(e);}
  finally{if(seq===previewSeq){el.classList.remove('pending');el.dataset.query=q.toString();}}
}
async function submitJob(ev){
  ev.preventDefault();const el=document.getElementById('submitted');
  const body={gamma:formValue('f-gamma'),y:formValue('f-y'),phi:formValue('f-phi')};
  const t=document.getElementById('f-target').value.trim();if(t)body.target=Number(t);
  const ts=formTargets();if(ts)body.targets=ts;
  if(document.getElementById('f-hq').checked)body.quantities=['H(q)'];
  if(document.getElementById('f-compute').checked)body.compute=true;
  const r=await fetch('/v1/jobs',{method:'POST',headers:Object.assign({'content-type':'application/json'},headers()),body:JSON.stringify(body)});
  const a=await r.json();
  if(!r.ok){el.innerHTML='<span class="warn">not submitted: '+esc(a.message)+(a.field?' ('+esc(a.field)+')':'')+'</span>';return;}
  el.innerHTML='<span id="submitted-job" data-id="'+a.id+'">job '+a.id+' '+(a.deduplicated?'(an identical job existed) ':'')+a.status+'</span> <a href="#job='+a.id+'" onclick="show('+a.id+')">show</a>';
  selected=a.id;await load();
}
const m=location.hash.match(/^#job=(\d+)$/);if(m)selected=Number(m[1]);
showToken();load();preview();setInterval(load,3000);
</script></body></html>
"##;
