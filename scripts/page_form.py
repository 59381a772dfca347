#!/usr/bin/env python3
"""Drives the web page's job form in headless Chromium over the DevTools protocol, as a user
would: types a particle, phi and a target key by key (Input.insertText), waits for the atlas's
estimate to appear under the form, clicks "submit" (mouse events at the button) and waits for
the new job's id; saves a screenshot.

    scripts/page_form.py URL SCREENSHOT.png [BROWSER]

Prints one JSON line: {"estimate": <the estimate's text>, "job": <id>}. Needs the PyPI
package websocket-client (.ci/run installs it). Used by cli/tests/page_form.rs."""

import base64
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request

import websocket


class Page:
    def __init__(self, ws_url):
        self.ws = websocket.create_connection(ws_url, suppress_origin=True, timeout=30)
        self.next_id = 0

    def call(self, method, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def js(self, expression):
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def until(self, what, expression, timeout=20.0):
        end = time.time() + timeout
        while time.time() < end:
            value = self.js(expression)
            if value:
                return value
            time.sleep(0.1)
        raise RuntimeError(f"timed out waiting for {what}")

    def type_into(self, element_id, text):
        self.js(f"(()=>{{const e=document.getElementById('{element_id}');e.value='';e.focus();}})()")
        for ch in text:
            self.call("Input.insertText", text=ch)

    def click(self, element_id):
        box = self.js(f"(()=>{{const r=document.getElementById('{element_id}').getBoundingClientRect();return [r.x+r.width/2,r.y+r.height/2];}})()")
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=box[0], y=box[1], button="left", clickCount=1)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(url, shot, browser="chromium"):
    port = free_port()
    profile = tempfile.mkdtemp()
    proc = subprocess.Popen(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--no-first-run",
         f"--remote-debugging-port={port}", "--remote-allow-origins=*", f"--user-data-dir={profile}",
         "--window-size=1300,900", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.time() + 30
        targets = None
        while time.time() < end:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json") as r:
                    targets = [t for t in json.load(r) if t.get("type") == "page"]
                if targets:
                    break
            except OSError:
                pass
            time.sleep(0.1)
        if not targets:
            raise RuntimeError("the browser's DevTools endpoint did not answer")
        page = Page(targets[0]["webSocketDebuggerUrl"])
        page.call("Page.enable")
        page.call("Page.navigate", url=url)
        page.until("the form", "document.readyState==='complete' && !!document.getElementById('f-gamma')")
        typed = (("gamma", "0.85"), ("y", "15"), ("phi", "0.12"), ("target", "0.2"))
        for field, text in typed:
            page.type_into("f-" + field, text)
        query = urllib.parse.urlencode(typed)
        # Only the answer to the final input counts: the page names the query an estimate
        # answers and dims it while a newer one is on its way.
        estimate = page.until(
            "the atlas's estimate of what was typed",
            "(()=>{const e=document.getElementById('estimate');const t=e.textContent;"
            "return !e.classList.contains('pending') && e.dataset.query===" + json.dumps(query) +
            " && t.includes('atlas estimate') && t.includes('the atlas meets this target') ? t : null;})()")
        page.click("f-submit")
        job = page.until("the submitted job", "(()=>{const e=document.getElementById('submitted-job');return e?Number(e.dataset.id):null;})()")
        page.until("the job in the list", f"document.getElementById('jobs').textContent.includes('answered from the atlas')")
        png = page.call("Page.captureScreenshot", format="png")["data"]
        with open(shot, "wb") as f:
            f.write(base64.b64decode(png))
        print(json.dumps({"estimate": estimate, "job": job}))
    finally:
        proc.kill()
        proc.wait()
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(*sys.argv[1:4])
