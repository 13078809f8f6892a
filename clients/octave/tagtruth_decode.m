function [p, reason] = tagtruth_decode(data)
% TAGTRUTH_DECODE  Decode one tagtruth native telemetry packet (version 1 or 2).
%   [p, reason] = tagtruth_decode(data) takes one UDP datagram as a uint8 vector and
%   returns a struct of its fields (names as in README.md "The native packet") and
%   reason = ''. For anything that is not exactly one valid packet of a known version,
%   p = [] and reason is 'bad length', 'bad magic', 'bad version' or 'bad CRC'.
%   Works in GNU Octave and MATLAB; assumes a little-endian host (x86, ARM).
  p = [];
  data = uint8(data(:)');
  if numel(data) < 8
    reason = 'bad length'; return;
  end
  if typecast(data(1:4), 'uint32') ~= uint32(hex2dec('52544754'))
    reason = 'bad magic'; return;
  end
  version = double(typecast(data(5:6), 'uint16'));
  len = double(typecast(data(7:8), 'uint16'));
  sizes = [208 280];
  if version < 1 || version > numel(sizes)
    reason = 'bad version'; return;
  end
  if len ~= sizes(version) || numel(data) ~= len
    reason = 'bad length'; return;
  end
  if tagtruth_crc32(data(1:len - 4)) ~= typecast(data(len - 3:len), 'uint32')
    reason = 'bad CRC'; return;
  end
  reason = '';
  u32 = @(off) double(typecast(data(off + 1:off + 4), 'uint32'));
  i64 = @(off) double(typecast(data(off + 1:off + 8), 'int64'));
  f64 = @(off, n) typecast(data(off + 1:off + 8 * n), 'double');
  p.version = version;
  p.seq = u32(8);
  p.flags = u32(12);
  p.frame = double(typecast(data(17:24), 'uint64'));
  p.capture_us = i64(24);
  p.send_us = i64(32);
  p.wall_offset_us = i64(40);
  p.attitude_rad = f64(48, 3);      % roll pitch yaw, 3-2-1 Euler angles of R_IB
  p.euler_rates_rad_s = f64(72, 3);
  p.body_rates_rad_s = f64(96, 3);  % p q r in B
  p.sigma_attitude_rad = f64(120, 3);
  p.sigma_body_rates_rad_s = f64(144, 3);
  p.q_IB = f64(168, 4);             % w x y z
  p.tags_used = double(typecast(data(201:202), 'uint16'));
  if version >= 2
    p.tracking = double(data(203));     % 0 searching, 1 tracked, 2 lost
    p.pivot_state = double(data(204));  % 0 learning, 1 locked, 2 moved
    p.mid_exposure_us = i64(204);
    c = f64(212, 6);                    % upper triangle rr rp ry pp py yy (rad^2)
    p.attitude_covariance = [c(1) c(2) c(3); c(2) c(4) c(5); c(3) c(5) c(6)];
    p.nis = f64(260, 1);                % NaN: no measurement in this frame
    p.loop_latency_us = u32(268);
    p.reinitialisations = u32(272);
  else
    p.tracking = NaN;
    p.pivot_state = NaN;
    p.mid_exposure_us = NaN;
    s = p.sigma_attitude_rad;
    p.attitude_covariance = diag(s .^ 2);
    p.nis = NaN;
    p.loop_latency_us = NaN;
    p.reinitialisations = NaN;
  end
end

function crc = tagtruth_crc32(bytes)
% zlib's CRC-32 (reflected polynomial 0xEDB88320), table driven.
  persistent table
  if isempty(table)
    table = zeros(1, 256, 'uint32');
    poly = uint32(hex2dec('EDB88320'));
    for n = 0:255
      c = uint32(n);
      for k = 1:8
        if bitand(c, 1)
          c = bitxor(bitshift(c, -1), poly);
        else
          c = bitshift(c, -1);
        end
      end
      table(n + 1) = c;
    end
  end
  crc = uint32(hex2dec('FFFFFFFF'));
  for b = bytes
    crc = bitxor(table(double(bitand(bitxor(crc, uint32(b)), 255)) + 1), bitshift(crc, -8));
  end
  crc = bitxor(crc, uint32(hex2dec('FFFFFFFF')));
end
