//! The plain web page at `/`: the jobs with progress bars and results, refreshed every few
//! seconds. The page itself holds no data; it reads `/v1/jobs` with the client token typed
//! into it (kept in the browser's local storage), so it is served without a token.

pub const PAGE: &str = r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>csm jobs</title>
<style>
body{font-family:system-ui,sans-serif;margin:2em;color:#222}
table{border-collapse:collapse;width:100%}td,th{border-bottom:1px solid #ddd;padding:4px 8px;text-align:left;vertical-align:top}
.bar{background:#eee;width:160px;height:12px;display:inline-block}.fill{background:#4a8;height:12px}
.status-failed{color:#b22}.status-succeeded{color:#282}.small{font-size:85%;color:#666}
</style></head><body>
<h1>csm jobs</h1>
<p class="small">Short-time transport coefficients of core-shell suspensions. API: <a href="/v1/openapi.json">/v1/openapi.json</a>.
Client token (if the server has one): <input id="token" type="password" size="24"> <button onclick="saveToken()">use</button></p>
<p id="msg"></p>
<table><thead><tr><th>id</th><th>status</th><th>gamma</th><th>y</th><th>phi</th><th>progress</th><th>Dt/D0t</th><th>Dr/D0r</th><th>K</th><th>eta/eta0</th></tr></thead>
<tbody id="jobs"></tbody></table>
<script>
function saveToken(){localStorage.setItem('csmToken',document.getElementById('token').value);load();}
function fmt(e){if(!e)return '';return e.value.toFixed(5)+(e.stderr!=null?' &plusmn; '+e.stderr.toFixed(5):'');}
function esc(s){return String(s).replace(/[&<>"]/g,c=>({'&':'&amp;','<':'&lt;','>':'&gt;','"':'&quot;'}[c]));}
async function load(){
  const t=localStorage.getItem('csmToken');const h=t?{'Authorization':'Bearer '+t}:{};
  try{
    const r=await fetch('/v1/jobs?limit=100',{headers:h});
    if(!r.ok){document.getElementById('msg').textContent='GET /v1/jobs: '+r.status+' (a client token may be needed)';return;}
    document.getElementById('msg').textContent='';
    const list=await r.json();let rows='';
    for(const j of list.results){
      const p=j.progress,pc=p.total?100*p.done/p.total:0,c=j.result.coefficients;
      const note=j.result.extrapolation?'<div class="small">'+esc(j.result.extrapolation.note)+'</div>':(j.error?'<div class="small">'+esc(j.error)+'</div>':'');
      rows+='<tr><td>'+j.id+'</td><td class="status-'+j.status+'">'+j.status+'</td><td>'+j.spec.gamma+'</td><td>'+esc(j.spec.y)+'</td><td>'+j.spec.phi+'</td>'+
        '<td><span class="bar"><div class="fill" style="width:'+pc.toFixed(1)+'%"></div></span> '+p.done+'/'+p.total+(p.preparing?' <span class="small">(preparing two-body tables)</span>':'')+note+'</td>'+
        '<td>'+(c?fmt(c.dt):'')+'</td><td>'+(c?fmt(c.dr):'')+'</td><td>'+(c?fmt(c.k):'')+'</td><td>'+(c?fmt(c.eta):'')+'</td></tr>';
    }
    document.getElementById('jobs').innerHTML=rows;
  }catch(e){document.getElementById('msg').textContent=String(e);}
}
load();setInterval(load,3000);
</script></body></html>
"#;
