//! One way to open the links of a process: one signing key (its replay state shared, a
//! link id per link) and one `.tlog` recorder for all of them. The daemon, the SITL shim
//! and the scripted ground station open their links through [`LinkSet`].

use std::path::Path;

use crate::connection::Link;
use crate::error::LinkError;
use crate::signing::SigningConfig;
use crate::tlog::TlogWriter;
use crate::types::Endpoint;

/// The shared signing and recording of a process's links.
#[derive(Debug, Default)]
pub struct LinkSet {
    signing: Option<SigningConfig>,
    tlog: Option<TlogWriter>,
    /// Links opened so far: the next link id.
    opened: usize,
}

impl LinkSet {
    pub fn new(signing: Option<SigningConfig>, tlog: Option<TlogWriter>) -> Self {
        Self {
            signing,
            tlog,
            opened: 0,
        }
    }

    /// The key from `key_file` (64 hex characters) if given, and a new `.tlog` at
    /// `tlog_file` if given. Errors name the file.
    pub fn from_files(
        key_file: Option<&Path>,
        tlog_file: Option<&Path>,
    ) -> Result<Self, LinkError> {
        let signing = key_file
            .map(|p| SigningConfig::from_key_file(p, 0))
            .transpose()?;
        let tlog = tlog_file
            .map(|p| {
                TlogWriter::create(p).map_err(|source| LinkError::Record {
                    path: p.to_path_buf(),
                    source,
                })
            })
            .transpose()?;
        Ok(Self::new(signing, tlog))
    }

    /// Let the links return unsigned frames to the caller, who decides per message (see
    /// [`SigningConfig::accept_unsigned`]).
    pub fn accept_unsigned(mut self, yes: bool) -> Self {
        if let Some(s) = &mut self.signing {
            s.accept_unsigned = yes;
        }
        self
    }

    pub fn signing(&self) -> Option<&SigningConfig> {
        self.signing.as_ref()
    }

    pub fn tlog(&self) -> Option<&TlogWriter> {
        self.tlog.as_ref()
    }

    /// Open `address` sending as `me`, signed with the next link id of the key (0, 1, ...
    /// in opening order) and recorded to the `.tlog`.
    pub async fn open(&mut self, address: &str, me: Endpoint) -> Result<Link, LinkError> {
        let signing = match &self.signing {
            Some(c) => {
                let id = u8::try_from(self.opened).map_err(|_| LinkError::TooManyLinks)?;
                Some(c.with_link_id(id))
            }
            None => None,
        };
        let mut link = Link::connect_with(address, me.system, me.component, signing).await?;
        if let Some(t) = &self.tlog {
            link = link.record_to(t.clone());
        }
        self.opened += 1;
        Ok(link)
    }
}
