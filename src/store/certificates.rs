//! The daemon's certificates: a draft (its request, the recordings' hashes it was made
//! of, the draft PDF) until an approver signs it, then the issued PDF, which never
//! changes (the table's triggers refuse any update or delete of an issued row, from
//! stagecal or from anything else that writes SQL).

use super::{sql, Store, StoreError};
use rusqlite::{params, OptionalExtension};

/// A signature: who authorised the certificate, in what role, when.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Signature {
    /// The user's name.
    pub by: String,
    /// The role printed beside it (the authority to sign).
    pub role: String,
    /// When, ns since the Unix epoch.
    pub at_ns: u64,
}

/// One certificate.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CertificateRow {
    /// Its unique number.
    pub number: String,
    /// The draft's request, JSON (what signing makes it again from).
    pub request: String,
    /// The recordings it rests on, JSON `[{"name", "sha256", "bytes"}]`, as drafted.
    pub recordings: String,
    /// The number of the certificate it corrects.
    pub replaces: Option<String>,
    /// Who drafted it (`None`: a daemon without users).
    pub drafted_by: Option<String>,
    /// When it was drafted, ns since the Unix epoch.
    pub drafted_ns: u64,
    /// `None`: a draft.
    pub signed: Option<Signature>,
    /// The PDF: the draft's, or once signed the issued one.
    pub pdf: Vec<u8>,
    /// Its SHA-256, hex.
    pub pdf_sha256: String,
}

/// What the store refuses of a certificate.
#[derive(Debug, thiserror::Error)]
pub enum CertificateStoreError {
    /// The store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// It was issued: it never changes.
    #[error("certificate {0} is issued and never changes; a correction is a new certificate that names it in `replaces`")]
    Issued(String),
    /// No certificate of this number.
    #[error("no certificate numbered {0}")]
    Unknown(String),
    /// A certificate's number differs from this one only in case.
    #[error("certificate number {number} differs from {other}, which this daemon has, only in case: give it a number of its own")]
    Taken {
        /// The number asked for.
        number: String,
        /// The one there.
        other: String,
    },
    /// The draft is no longer the one the signer was shown.
    #[error("the draft of certificate {0} is not the one named or read for signing (drafted again meanwhile, or `draft_sha256` names another: its pdf_sha256 in GET /api/v1/certificates, lower-case hex): read it again and sign that")]
    DraftChanged(String),
}

const COLUMNS: &str = "number, request, recordings, replaces, drafted_by, drafted_ns, \
                       signed_by, signer_role, signed_ns, pdf, pdf_sha256, state";

fn ns(v: i64) -> u64 {
    u64::try_from(v).unwrap_or(0)
}

fn decode(r: &rusqlite::Row<'_>) -> rusqlite::Result<Result<CertificateRow, StoreError>> {
    let number: String = r.get(0)?;
    let state: String = r.get(11)?;
    let signed = match (
        state.as_str(),
        r.get::<_, Option<String>>(6)?,
        r.get::<_, Option<String>>(7)?,
        r.get::<_, Option<i64>>(8)?,
    ) {
        ("draft", None, None, None) => None,
        ("issued", Some(by), Some(role), Some(at)) => Some(Signature {
            by,
            role,
            at_ns: ns(at),
        }),
        _ => {
            return Ok(Err(StoreError::Corrupt {
                what: format!(
                    "certificates row {number:?}: state {state:?} and its signature disagree"
                ),
            }))
        }
    };
    Ok(Ok(CertificateRow {
        number,
        request: r.get(1)?,
        recordings: r.get(2)?,
        replaces: r.get(3)?,
        drafted_by: r.get(4)?,
        drafted_ns: ns(r.get(5)?),
        signed,
        pdf: r.get(9)?,
        pdf_sha256: r.get(10)?,
    }))
}

fn int(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

impl Store {
    /// Stores a draft, replacing a draft of the same number; an issued number is
    /// [`CertificateStoreError::Issued`].
    pub fn put_draft(&self, c: &CertificateRow) -> Result<(), CertificateStoreError> {
        let mut conn = self.conn();
        let tx = conn.transaction().map_err(sql("store draft certificate"))?;
        let state: Option<String> = tx
            .query_row(
                "SELECT state FROM certificates WHERE number = ?1",
                [&c.number],
                |r| r.get(0),
            )
            .optional()
            .map_err(sql("store draft certificate"))?;
        if state.as_deref() == Some("issued") {
            return Err(CertificateStoreError::Issued(c.number.clone()));
        }
        // Numbers that differ only in case are one number to a reader.
        let other: Option<String> = tx
            .query_row(
                "SELECT number FROM certificates WHERE number = ?1 COLLATE NOCASE AND number <> ?1",
                [&c.number],
                |r| r.get(0),
            )
            .optional()
            .map_err(sql("store draft certificate"))?;
        if let Some(other) = other {
            return Err(CertificateStoreError::Taken {
                number: c.number.clone(),
                other,
            });
        }
        tx.execute(
            "INSERT INTO certificates (number, state, request, recordings, replaces, drafted_by, drafted_ns, pdf, pdf_sha256)
             VALUES (?1, 'draft', ?2, ?3, ?4, ?5, ?6, ?7, ?8)
             ON CONFLICT (number) DO UPDATE SET request = excluded.request,
                 recordings = excluded.recordings, replaces = excluded.replaces,
                 drafted_by = excluded.drafted_by, drafted_ns = excluded.drafted_ns,
                 pdf = excluded.pdf, pdf_sha256 = excluded.pdf_sha256",
            params![
                c.number,
                c.request,
                c.recordings,
                c.replaces,
                c.drafted_by,
                int(c.drafted_ns),
                c.pdf,
                c.pdf_sha256
            ],
        )
        .map_err(sql("store draft certificate"))?;
        tx.commit().map_err(sql("store draft certificate"))?;
        Ok(())
    }

    /// Issues the draft `number`, which must still be the draft whose PDF has SHA-256
    /// `draft_sha256` (the one the signed PDF was made from), with its signed PDF, and
    /// records the issue in the audit log in the same transaction (`action`: the
    /// request), so that no issued row is ever without its entry. Of two signers at
    /// once, one issues it and the other is told it is issued; a draft drafted again
    /// meanwhile is [`CertificateStoreError::DraftChanged`].
    pub fn issue(
        &self,
        number: &str,
        draft_sha256: &str,
        signature: &Signature,
        pdf: &[u8],
        pdf_sha256: &str,
        action: &str,
    ) -> Result<(), CertificateStoreError> {
        let mut conn = self.conn();
        let tx = conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)
            .map_err(sql("issue certificate"))?;
        let n = tx
            .execute(
                "UPDATE certificates SET state = 'issued', signed_by = ?2, signer_role = ?3,
                     signed_ns = ?4, pdf = ?5, pdf_sha256 = ?6
                 WHERE number = ?1 AND state = 'draft' AND pdf_sha256 = ?7",
                params![
                    number,
                    signature.by,
                    signature.role,
                    int(signature.at_ns),
                    pdf,
                    pdf_sha256,
                    draft_sha256
                ],
            )
            .map_err(sql("issue certificate"))?;
        if n == 1 {
            let note = super::audit::issued(number, pdf_sha256, &signature.by, &signature.role);
            super::audit::append_in(
                &tx,
                signature.at_ns,
                &format!("user {}", signature.by),
                action,
                &note,
            )?;
            tx.commit().map_err(sql("issue certificate"))?;
            return Ok(());
        }
        drop(tx);
        drop(conn);
        match self.certificate(number)? {
            Some(c) if c.signed.is_some() => Err(CertificateStoreError::Issued(number.to_string())),
            Some(_) => Err(CertificateStoreError::DraftChanged(number.to_string())),
            None => Err(CertificateStoreError::Unknown(number.to_string())),
        }
    }

    /// The certificate `number`, if any.
    pub fn certificate(&self, number: &str) -> Result<Option<CertificateRow>, StoreError> {
        let conn = self.read();
        let found = conn
            .query_row(
                &format!("SELECT {COLUMNS} FROM certificates WHERE number = ?1"),
                [number],
                decode,
            )
            .optional()
            .map_err(sql("get certificate"))?;
        found.transpose()
    }

    /// Every certificate, newest draft first.
    pub fn certificates(&self) -> Result<Vec<CertificateRow>, StoreError> {
        let conn = self.read();
        let mut stmt = conn
            .prepare(&format!(
                "SELECT {COLUMNS} FROM certificates ORDER BY drafted_ns DESC, number"
            ))
            .map_err(sql("list certificates"))?;
        let rows = stmt
            .query_map([], decode)
            .map_err(sql("list certificates"))?;
        let mut out = Vec::new();
        for r in rows {
            out.push(r.map_err(sql("list certificates"))??);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draft(number: &str, pdf: &[u8]) -> CertificateRow {
        CertificateRow {
            number: number.into(),
            request: "{}".into(),
            recordings: "[]".into(),
            replaces: None,
            drafted_by: Some("op".into()),
            drafted_ns: 5,
            signed: None,
            pdf: pdf.to_vec(),
            pdf_sha256: "00".into(),
        }
    }

    #[test]
    fn a_draft_is_replaced_until_issued_then_never_changes() {
        let s = Store::open_in_memory().unwrap();
        s.put_draft(&draft("C-1", b"one")).unwrap();
        s.put_draft(&draft("C-1", b"two")).unwrap();
        assert_eq!(s.certificate("C-1").unwrap().unwrap().pdf, b"two");
        let sig = Signature {
            by: "ada".into(),
            role: "Head of calibration".into(),
            at_ns: 9,
        };
        assert!(matches!(
            s.issue("C-1", "not the draft's", &sig, b"signed", "ab", "POST"),
            Err(CertificateStoreError::DraftChanged(_))
        ));
        s.issue("C-1", "00", &sig, b"signed", "ab", "POST").unwrap();
        let c = s.certificate("C-1").unwrap().unwrap();
        assert_eq!(c.signed, Some(sig.clone()));
        assert_eq!(c.pdf, b"signed");
        assert!(matches!(
            s.issue("C-1", "ab", &sig, b"again", "cd", "POST"),
            Err(CertificateStoreError::Issued(_))
        ));
        assert!(matches!(
            s.put_draft(&draft("C-1", b"three")),
            Err(CertificateStoreError::Issued(_))
        ));
        assert!(matches!(
            s.issue("C-2", "00", &sig, b"x", "y", "POST"),
            Err(CertificateStoreError::Unknown(_))
        ));
        // Not even SQL of its own changes or deletes an issued row.
        let conn = s.conn();
        let edit = conn.execute(
            "UPDATE certificates SET pdf = x'00' WHERE number = 'C-1'",
            [],
        );
        assert!(edit.unwrap_err().to_string().contains("never changes"));
        let delete = conn.execute("DELETE FROM certificates WHERE number = 'C-1'", []);
        assert!(delete.unwrap_err().to_string().contains("never deleted"));
        // `INSERT OR REPLACE` deletes the old row without its delete trigger.
        let replace = conn.execute(
            "INSERT OR REPLACE INTO certificates SELECT number, state, request, recordings, replaces, drafted_by, drafted_ns, 'mallory', signer_role, signed_ns, pdf, pdf_sha256 FROM certificates WHERE number = 'C-1'",
            [],
        );
        assert!(replace.unwrap_err().to_string().contains("never replaced"));
        drop(conn);
        // A number of another case is the same number to a reader.
        assert!(matches!(
            s.put_draft(&draft("c-1", b"x")),
            Err(CertificateStoreError::Taken { .. })
        ));
        let conn = s.conn();
        drop(conn);
        assert_eq!(s.certificate("C-1").unwrap().unwrap().pdf, b"signed");
        assert_eq!(s.certificates().unwrap().len(), 1);
    }
}
