//! HTTPS on the daemon's own listener: `[daemon] tls_cert` and `tls_key` (PEM), read
//! once at start into a rustls server configuration (the ring provider, as the client
//! of the central store uses; TLS 1.2 and 1.3; HTTP/1.1 by ALPN). A file that is
//! missing, holds no certificate or no key, or a key that is not the certificate's,
//! stops the daemon at start naming the file (exit 2), never at the first client.

use crate::outcome::Unusable;
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use std::path::Path;
use std::sync::Arc;

/// The acceptor of `cert` and `key`.
pub fn acceptor(cert: &Path, key: &Path) -> Result<tokio_rustls::TlsAcceptor, Unusable> {
    let at = |key: &str, p: &Path| format!("daemon.{key} {}", p.display());
    let read =
        |k: &str, p: &Path| std::fs::read(p).map_err(|e| Unusable::new(at(k, p), e.to_string()));
    let cert_pem = read("tls_cert", cert)?;
    let key_pem = read("tls_key", key)?;
    let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_slice_iter(&cert_pem)
        .collect::<Result<_, _>>()
        .map_err(|e| Unusable::new(at("tls_cert", cert), format!("not PEM certificates: {e}")))?;
    if chain.is_empty() {
        return Err(Unusable::new(
            at("tls_cert", cert),
            "holds no certificate (a PEM block BEGIN CERTIFICATE)",
        ));
    }
    let private = PrivateKeyDer::from_pem_slice(&key_pem).map_err(|e| {
        Unusable::new(
            at("tls_key", key),
            format!("holds no private key (PEM PKCS#8, PKCS#1 or SEC1): {e}"),
        )
    })?;
    // ring, as `store::central`'s client says why: rustls marks it deprecated for its
    // lack of post-quantum key exchange, which aws-lc-rs (a C and cmake build) has.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let mut config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| Unusable::new("daemon TLS", e.to_string()))?
        .with_no_client_auth()
        .with_single_cert(chain, private)
        .map_err(|e| {
            Unusable::new(
                format!("{} and {}", at("tls_cert", cert), at("tls_key", key)),
                format!("not a certificate and its key: {e}"),
            )
        })?;
    config.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(tokio_rustls::TlsAcceptor::from(Arc::new(config)))
}
