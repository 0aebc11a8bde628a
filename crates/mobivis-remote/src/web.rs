//! The page and the files it fetches:
//!
//! - `GET /` — the browser client (the repository's `web/`: plain HTML,
//!   CSS and JS modules, compiled in); `/app.js`, `/app.css`,
//!   `/remote.js`, `/local.js`, `/tf.js` — its code;
//! - `GET /pkg/FILE` — the local renderer's WebAssembly package, from the
//!   `--web` folder `web/build.sh` wrote (404 with a clear message where
//!   there is none: the page then renders remotely only);
//! - `GET /api/files/NAME` — the files dataset `NAME` is made of, as names
//!   relative to the dataset (JSON `{"name", "files"}`), and
//!   `GET /api/files/NAME/FILE` — one of them: what the page's local mode
//!   downloads to render on the device. `--remote-only` turns both off
//!   (403): the voxels then never leave the server.
//!
//! Only files of a catalog dataset are served, each checked to be a plain
//! file inside `--data` (links leading out refused); no server path reaches
//! a client.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use axum::Router;
use axum::extract::{Path as UrlPath, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;

use crate::catalog::{Dataset, Kind};
use crate::server::Shared;

/// The browser client's page.
const INDEX_HTML: &str = include_str!("../../../web/index.html");
/// The browser client's code: the UI.
const APP_JS: &str = include_str!("../../../web/app.js");
/// The remote renderer (the WebSocket session).
const REMOTE_JS: &str = include_str!("../../../web/remote.js");
/// The local renderer (the wasm package's driver).
const LOCAL_JS: &str = include_str!("../../../web/local.js");
/// The transfer-function editor.
const TF_JS: &str = include_str!("../../../web/tf.js");
/// The browser client's style.
const APP_CSS: &str = include_str!("../../../web/app.css");

/// The routes of the page and its files.
pub(crate) fn routes(router: Router<Arc<Shared>>) -> Router<Arc<Shared>> {
    const JS: &str = "text/javascript; charset=utf-8";
    router
        .route("/", get(index))
        .route("/index.html", get(index))
        .route("/app.js", get(|| async { asset(JS, APP_JS) }))
        .route("/remote.js", get(|| async { asset(JS, REMOTE_JS) }))
        .route("/local.js", get(|| async { asset(JS, LOCAL_JS) }))
        .route("/tf.js", get(|| async { asset(JS, TF_JS) }))
        .route("/app.css", get(|| async { asset("text/css; charset=utf-8", APP_CSS) }))
        .route("/pkg/{file}", get(pkg))
        .route("/api/files/{name}", get(files))
        .route("/api/files/{name}/{*file}", get(file))
}

fn asset(kind: &'static str, body: &'static str) -> Response {
    ([(header::CONTENT_TYPE, kind)], body).into_response()
}

async fn index(State(sh): State<Arc<Shared>>) -> Response {
    // The token is URL-safe by construction (hex, or checked by Token::new).
    // The first dataset a page shows (a catalog name: URL- and HTML-safe).
    let page = INDEX_HTML
        .replace("{{TOKEN}}", sh.token.as_str())
        .replace("{{DATASET}}", sh.default_dataset().unwrap_or(""))
        // Whether the page can render on the device: a web build to load, data it may download.
        .replace("{{LOCAL}}", if sh.config.web.is_some() && sh.config.share_data { "1" } else { "0" });
    ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], page).into_response()
}

fn not_found(why: String) -> Response {
    (StatusCode::NOT_FOUND, format!("404: {why}\n")).into_response()
}

/// The content type of a package file, `None` for names it does not hold.
fn package_type(name: &str) -> Option<&'static str> {
    let plain = !name.is_empty() && name.bytes().all(|c| c.is_ascii_alphanumeric() || b"._-".contains(&c));
    if !plain || name.starts_with('.') {
        return None;
    }
    if name.ends_with(".wasm") {
        Some("application/wasm")
    } else if name.ends_with(".js") {
        Some("text/javascript; charset=utf-8")
    } else {
        None
    }
}

async fn pkg(State(sh): State<Arc<Shared>>, UrlPath(name): UrlPath<String>) -> Response {
    let Some(kind) = package_type(&name) else { return not_found(format!("no package file '{name}'")) };
    let Some(dir) = &sh.config.web else {
        return not_found(
            "local rendering is unavailable: this server has no web build (run `bash web/build.sh`)".into(),
        );
    };
    match tokio::fs::read(dir.join("pkg").join(&name)).await {
        Ok(bytes) => ([(header::CONTENT_TYPE, kind)], bytes).into_response(),
        Err(e) => not_found(format!("{name}: {e}")),
    }
}

/// The files of dataset `d`: the folder names are relative to, and the
/// names (a folder dataset's files under the folder's own name, so the
/// page reads them as that folder).
pub(crate) fn dataset_files(data: &Path, d: &Dataset) -> Result<(PathBuf, Vec<String>), String> {
    if !matches!(d.kind, Kind::Volume | Kind::Dicom | Kind::BakedVolume) {
        return Err(format!("dataset '{}' is not a volume: the page renders volumes only", d.name));
    }
    let paths = mobivis_io::volume_files(&d.path).map_err(|e| e.to_string())?;
    let base = d.path.parent().unwrap_or(Path::new("")).to_path_buf();
    let root = data.canonicalize().map_err(|e| format!("the data folder: {e}"))?;
    let mut names = Vec::with_capacity(paths.len());
    for p in paths {
        let meta = std::fs::symlink_metadata(&p).map_err(|e| format!("dataset '{}': {e}", d.name))?;
        let real = p.canonicalize().map_err(|e| format!("dataset '{}': {e}", d.name))?;
        if !meta.is_file() || !real.starts_with(&root) {
            return Err(format!("dataset '{}': one of its files is not a plain file inside the data folder", d.name));
        }
        let rel = p.strip_prefix(&base).map_err(|_| format!("dataset '{}': a file outside its folder", d.name))?;
        names.push(rel.to_string_lossy().replace('\\', "/"));
    }
    Ok((base, names))
}

/// The dataset's files, or why the page may not have them.
fn lookup(sh: &Shared, name: &str) -> Result<(PathBuf, Vec<String>), Response> {
    if !sh.config.share_data {
        return Err((
            StatusCode::FORBIDDEN,
            "403: this server renders remotely only (--remote-only): the data stays on the server\n",
        )
            .into_response());
    }
    let d = sh.catalog.get(name).map_err(|e| not_found(e.to_string()))?;
    dataset_files(&sh.config.data, d).map_err(not_found)
}

async fn files(State(sh): State<Arc<Shared>>, UrlPath(name): UrlPath<String>) -> Response {
    match lookup(&sh, &name) {
        Ok((_, names)) => {
            let body = serde_json::json!({"name": name, "files": names}).to_string();
            ([(header::CONTENT_TYPE, "application/json")], body).into_response()
        }
        Err(r) => r,
    }
}

async fn file(State(sh): State<Arc<Shared>>, UrlPath((name, file)): UrlPath<(String, String)>) -> Response {
    let (base, names) = match lookup(&sh, &name) {
        Ok(v) => v,
        Err(r) => return r,
    };
    // Only the names the listing gave: nothing else of the folder.
    if !names.contains(&file) {
        return not_found(format!("dataset '{name}' has no file '{}'", file.chars().take(80).collect::<String>()));
    }
    match tokio::fs::read(base.join(&file)).await {
        Ok(bytes) => ([(header::CONTENT_TYPE, "application/octet-stream")], bytes).into_response(),
        Err(e) => not_found(format!("{file}: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn package_names_are_plain_js_or_wasm() {
        assert_eq!(package_type("mobivis_web_bg.wasm"), Some("application/wasm"));
        assert!(package_type("mobivis_web.js").is_some());
        for bad in ["../x.js", ".hidden.js", "a/b.js", "x.html", ""] {
            assert_eq!(package_type(bad), None, "{bad}");
        }
    }
}
