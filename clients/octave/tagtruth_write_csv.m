function tagtruth_write_csv(packets, file)
% TAGTRUTH_WRITE_CSV  Write decoded packets (tagtruth_receive) to a CSV file, one row
%   per packet, doubles printed exactly (%.17g). Version-1 packets have NaN in the
%   version-2 columns.
  f = fopen(file, 'w');
  fprintf(f, ['version,seq,flags,frame,capture_us,send_us,roll_rad,pitch_rad,yaw_rad,' ...
              'p_rad_s,q_rad_s,r_rad_s,sigma_roll_rad,sigma_pitch_rad,sigma_yaw_rad,' ...
              'qw,qx,qy,qz,tags_used,tracking,mid_exposure_us,cov_rr,cov_rp,cov_ry,' ...
              'cov_pp,cov_py,cov_yy,nis,reinitialisations\n']);
  for k = 1:numel(packets)
    p = packets{k};
    c = p.attitude_covariance;
    v = [p.version, p.seq, p.flags, p.frame, p.capture_us, p.send_us, p.attitude_rad, ...
         p.body_rates_rad_s, p.sigma_attitude_rad, p.q_IB, p.tags_used, p.tracking, ...
         p.mid_exposure_us, c(1, 1), c(1, 2), c(1, 3), c(2, 2), c(2, 3), c(3, 3), p.nis, ...
         p.reinitialisations];
    fprintf(f, '%.17g', v(1));
    fprintf(f, ',%.17g', v(2:end));
    fprintf(f, '\n');
  end
  fclose(f);
end
