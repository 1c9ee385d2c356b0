//! The live web view's command-line flags, shared by `run` and `demo`.

use super::WebOptions;
use crate::error::InvalidInput;

/// The live web view's flags (`run` and `demo`).
#[derive(Debug, Clone, clap::Args, Default)]
pub struct WebArgs {
    /// Serve the live web view at ADDR:PORT (e.g. 127.0.0.1:8080; port 0: any free one). The
    /// URL is printed at start; a loopback address unless --web-token-file is given.
    #[arg(long, value_name = "ADDR:PORT")]
    pub web: Option<String>,
    /// The web view's controls need this token (a file only its owner may read); without it
    /// one is made up and printed, in the URL, at start.
    #[arg(long, value_name = "FILE", requires = "web")]
    pub web_token_file: Option<std::path::PathBuf>,
}

impl WebArgs {
    /// The view asked for, checked (a bad address, or a wide one without a token file, is bad
    /// input).
    pub fn options(&self) -> anyhow::Result<Option<WebOptions>> {
        match &self.web {
            Some(addr) => WebOptions::parse(addr, self.web_token_file.as_deref())
                .map(Some)
                .map_err(|e| InvalidInput(e.to_string()).into()),
            None => Ok(None),
        }
    }
}
